#!/usr/bin/env python3
"""Two `osop run-bop` results on one BOP split, target by target.

  scripts/compare_runs.py DATASET A.csv B.csv

For every (scene, image, object) both runs estimated: whether the two top-scored estimates
have the same rotation (within 1 deg), and, where they do and A's is near a GT instance
(rotation within 15 deg, viewing ray within 0.03), each run's signed relative depth error
(tz - tz_gt) / tz_gt. Tells a change of placement (same estimates, other translations)
from a change of which estimates reach the top."""
import csv, json, math, os, statistics as st, sys
root, a, b = sys.argv[1:4]
def load(p):
    d = {}
    for r in list(csv.reader(open(p)))[1:]:
        k = (int(r[0]), int(r[1]), int(r[2])); s = float(r[3])
        R = [float(x) for x in r[4].split()]; t = [float(x) for x in r[5].split()]
        if k not in d or s > d[k][0]: d[k] = (s, R, t)
    return d
def ang(R1, R2):  # angle of R1^T R2
    tr = sum(R1[3 * i + j] * R2[3 * i + j] for i in range(3) for j in range(3))
    return math.degrees(math.acos(max(-1, min(1, (tr - 1) / 2))))
A, B = load(a), load(b)
gt = {}
for sc in os.listdir(os.path.join(root, "test")):
    g = json.load(open(os.path.join(root, "test", sc, "scene_gt.json")))
    for im, objs in g.items():
        for o in objs: gt.setdefault((int(sc), int(im), o["obj_id"]), []).append((o["cam_R_m2c"], o["cam_t_m2c"]))
same = diff = 0; rows = []
for k in A.keys() & B.keys():
    s_ = ang(A[k][1], B[k][1]) < 1
    same += s_; diff += not s_
    if not s_: continue
    ta, tb = A[k][2], B[k][2]
    for R, t in gt.get(k, []):
        if ang(R, A[k][1]) < 15 and math.hypot(ta[0] / ta[2] - t[0] / t[2], ta[1] / ta[2] - t[1] / t[2]) < 0.03:
            rows.append(((ta[2] - t[2]) / t[2] * 100, (tb[2] - t[2]) / t[2] * 100))
print("top estimates: same rotation %d, different %d" % (same, diff))
if rows:
    print("  same rotation and near a GT instance: %d; signed depth %% median %.2f -> %.2f; |depth| %% median %.2f -> %.2f; B nearer the truth for %d, "
          "further for %d" % (len(rows), st.median(r[0] for r in rows), st.median(r[1] for r in rows), st.median(abs(r[0]) for r in rows),
                              st.median(abs(r[1]) for r in rows), sum(abs(r[1]) < abs(r[0]) - 1e-9 for r in rows),
                              sum(abs(r[1]) > abs(r[0]) + 1e-9 for r in rows)))
