#!/usr/bin/env python3
"""Where a BOP result's pose accuracy is lost: every estimate given its ground truth's depth
(moved along its viewing ray, so its image stays), its rotation, or both, written as three
results files for `osop eval`. The ground truth is the instance of the estimate's object in
its image whose centre lies nearest the estimate's viewing ray. A decomposition for reading
results, not a method: nothing may be chosen on the test set with it.
  scripts/pose_oracle.py DATASET RESULTS.csv OUT   -> OUT_depth.csv, OUT_rotation.csv, OUT_both.csv"""
import csv, json, os, sys
import numpy as np

root, src, out = sys.argv[1:4]
rows = list(csv.reader(open(src)))
head, body = rows[0], rows[1:]
scene_gt = {}
def gt_of(scene, image):
    if scene not in scene_gt:
        scene_gt[scene] = json.load(open(os.path.join(root, "test", "%06d" % scene, "scene_gt.json")))
    return scene_gt[scene].get(str(image), [])
def rotation(values):  # the nearest rotation: ground-truth files round R to a few digits
    U, _, Vt = np.linalg.svd(np.array(values, dtype=float).reshape(3, 3))
    return U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt
def row(r, R, t):
    return r[:4] + [" ".join("%.12g" % v for v in R.ravel()), " ".join("%.12g" % v for v in t)] + r[6:]
made = {"depth": [], "rotation": [], "both": []}
for r in body:
    scene, image, obj = int(r[0]), int(r[1]), int(r[2])
    R = np.array([float(v) for v in r[4].split()]).reshape(3, 3)
    t = np.array([float(v) for v in r[5].split()])
    gts = [g for g in gt_of(scene, image) if g["obj_id"] == obj]
    if not gts or t[2] <= 0:  # nothing to take from: the estimate as it is
        for k in made: made[k].append(r)
        continue
    g = min(gts, key=lambda g: np.linalg.norm(np.array(g["cam_t_m2c"][:2]) / g["cam_t_m2c"][2] - t[:2] / t[2]))
    Rg, tg = rotation(g["cam_R_m2c"]), np.array(g["cam_t_m2c"], dtype=float)
    t_depth = t * (tg[2] / t[2])
    made["depth"].append(row(r, R, t_depth))
    made["rotation"].append(row(r, Rg, t))
    made["both"].append(row(r, Rg, t_depth))
for k, rs in made.items():
    with open("%s_%s.csv" % (out, k), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        w.writerows(rs)
