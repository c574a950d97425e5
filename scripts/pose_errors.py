#!/usr/bin/env python3
"""Where a BOP result's pose errors lie: for every GT target, the best-scored estimate of
its object in its image; rotation error (deg), the error of the projected centre (px), and
the relative depth error |tz - tz_gt| / tz_gt; then the signed depth error of well-placed
estimates (the best-scored of the object's estimates in the image within 20 px and 15 deg of
a GT instance), all and by the instance's visible box, the bias --rgb-distance-scale corrects.
  scripts/pose_errors.py DATASET RESULTS.csv [TARGETS.json]"""
import csv, json, math, os, sys
root, res = sys.argv[1], sys.argv[2]
targets = json.load(open(sys.argv[3] if len(sys.argv) > 3 else os.path.join(root, "test_targets_bop19.json")))
est = {}
for r in csv.DictReader(open(res)):
    k = (int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"]))
    R = [float(x) for x in r["R"].split()]; t = [float(x) for x in r["t"].split()]
    est.setdefault(k, []).append((float(r["score"]), R, t))
def rot_err(A, B):
    tr = sum(A[i] * B[i] for i in range(9))  # trace(A^T B)
    return math.degrees(math.acos(max(-1, min(1, (tr - 1) / 2))))
rows, placed = [], []  # placed: (signed depth rel, visible box px) of well-placed estimates
for sc in sorted({t["scene_id"] for t in targets}):
    d = os.path.join(root, "test", "%06d" % sc)
    gt = json.load(open(os.path.join(d, "scene_gt.json")))
    info = json.load(open(os.path.join(d, "scene_gt_info.json")))
    cam = json.load(open(os.path.join(d, "scene_camera.json")))
    for t in targets:
        if t["scene_id"] != sc: continue
        im = t["im_id"]; K = cam[str(im)]["cam_K"]
        for j, g in enumerate(gt[str(im)]):
            if g["obj_id"] != t["obj_id"]: continue
            vis = info[str(im)][j]["visib_fract"]
            e = sorted(est.get((sc, im, g["obj_id"]), []), key=lambda x: -x[0])
            Rg = g["cam_R_m2c"]; tg = g["cam_t_m2c"]
            p = lambda v: (K[0] * v[0] / v[2] + K[2], K[4] * v[1] / v[2] + K[5])
            b = p(tg)
            # Well placed: the best-scored of the object's estimates within 20 px and 15 deg of this instance.
            near_this = [x for x in e if math.hypot(p(x[2])[0] - b[0], p(x[2])[1] - b[1]) < 20 and rot_err(x[1], Rg) < 15]
            if near_this:
                box = info[str(im)][j]["bbox_visib"]
                placed.append(((near_this[0][2][2] - tg[2]) / tg[2], max(box[2], box[3])))
            if not e: rows.append((g["obj_id"], vis, None, None, None)); continue
            _, R, tt = e[0]
            a = p(tt)
            rows.append((g["obj_id"], vis, rot_err(R, Rg), math.hypot(a[0] - b[0], a[1] - b[1]), (tt[2] - tg[2]) / tg[2]))
def q(v, f): v = sorted(v); return v[min(len(v) - 1, int(f * len(v)))] if v else float("nan")
ok = [r for r in rows if r[2] is not None]
print(f"{len(rows)} targets, {len(ok)} with an estimate")
for name, i in (("rotation deg", 2), ("centre px", 3), ("|depth| rel", 4)):
    v = [abs(r[i]) for r in ok]
    print(f"  {name:13s} quartiles {q(v,.25):.3g} / {q(v,.5):.3g} / {q(v,.75):.3g}")
near = [r for r in ok if r[3] < 20]
print(f"  centre within 20 px: {len(near)}; of those rotation < 30 deg: {sum(r[2] < 30 for r in near)}; "
      f"|depth| rel of those: {q([abs(r[4]) for r in near if r[2] < 30], .5):.3g} median")
for lo, hi in ((0, .5), (.5, .8), (.8, 1.01)):
    v = [r for r in near if lo <= r[1] < hi]
    if v: print(f"  visib {lo:.1f}-{hi:.1f}: {len(v)} near; |depth| rel median {q([abs(r[4]) for r in v], .5):.3g}, "
                f"signed mean {sum(r[4] for r in v)/len(v):.3g}")

# Signed depth error of well-placed estimates (docs/results.md, session 25).
for name, keep in (("all", lambda px: True), ("box < 40 px", lambda px: px < 40), ("box >= 40 px", lambda px: px >= 40)):
    v = [z for z, px in placed if keep(px)]
    if v: print(f"  well placed (20 px, 15 deg), {name}: {len(v)}; signed depth rel quartiles "
                f"{100*q(v,.25):+.2f} / {100*q(v,.5):+.2f} / {100*q(v,.75):+.2f} %, |depth| rel median {100*q([abs(z) for z in v],.5):.2f} %")
