#!/usr/bin/env python3
"""Rescore a `osop run-bop` result offline, from the figures its detections file keeps.

  scripts/rescore.py RESULTS.csv OUT FORMULA [K]

FORMULA is a Python expression of s1 (the stage-1 component's mean probability), score (the estimate's own score), colour (its colour agreement with the object, 0 where the run kept none), edge (how well the model's outline at the pose lies
on the image's edges, 0 where the run kept none), refined (1 where the RGB pose was refined on the image's
colours, contour_refined; 0 where not or the run kept none), region (its pose's region fit, region_fit, 0 where
the run kept none), sim (the
best template's stage-2 similarity, negatives as 0), px (the component's stage-1 pixels),
rank (its place among the image's components, largest first) and best (the highest score
among the object's estimates in the same image that K keeps); `math` is at hand.
K keeps only the estimates of components ranked below K (a run with --max-instances 8
then stands for any smaller --max-instances). Writes OUT.csv and OUT.csv.detections.json
for `osop eval`. "s1*sim" with K = 3 reproduces the estimator's default score."""
import csv, json, math, sys

src, out, formula = sys.argv[1:4]
K = int(sys.argv[4]) if len(sys.argv) > 4 else 1 << 30
rows = list(csv.reader(open(src)))
head, body = rows[0], rows[1:]
dets = json.load(open(src + ".detections.json"))
if len(dets) != len(body):
    sys.exit("rescore: %s has %d rows but its detections file %d entries" % (src, len(body), len(dets)))
if dets and "stage1_score" not in dets[0]:
    sys.exit("rescore: %s.detections.json has no stage-1 figures (made before they were written)" % src)
code = compile(formula, "formula", "eval")
best = {}  # (scene, image, object) -> the highest score among the estimates K keeps
for r, d in zip(body, dets):
    if (int(r[0]), int(r[1]), int(r[2])) != (d["scene_id"], d["image_id"], d["category_id"]):
        sys.exit("rescore: row %s does not match detection %s" % (r[:3], d))
    if d["stage1_rank"] < K:
        key = (d["scene_id"], d["image_id"], d["category_id"])
        best[key] = max(best.get(key, d["score"]), d["score"])
out_rows, out_dets = [], []
for r, d in zip(body, dets):
    if d["stage1_rank"] >= K:
        continue
    s = float(eval(code, {"math": math, "s1": d["stage1_score"], "sim": max(0.0, d["similarity"]), "score": d["score"],
                          "colour": d.get("colour", 0.0), "edge": d.get("edge_fit", 0.0),
                          "refined": d.get("contour_refined", 0), "region": d.get("region_fit", 0.0),
                          "px": d["stage1_pixels"], "rank": d["stage1_rank"],
                          "best": best[(d["scene_id"], d["image_id"], d["category_id"])]}))
    out_rows.append(r[:3] + ["%.6f" % s] + r[4:])
    out_dets.append(dict(d, score=s))
with open(out + ".csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(head)
    w.writerows(out_rows)
with open(out + ".csv.detections.json", "w") as f:
    json.dump(out_dets, f)
