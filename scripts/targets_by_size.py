#!/usr/bin/env python3
"""Splits a BOP split's targets by object size, so that `osop eval --targets` scores each size apart.

  scripts/targets_by_size.py DATASET OUT_PREFIX [EDGES]

A target's size is the larger side of the visible box (scene_gt_info.json bbox_visib, image
pixels) of its object's most visible instance. Writes OUT_PREFIX_LO-HI.json per bucket of
EDGES (default 0,60,100,160,10000) and prints each bucket's targets and instances.
"""
import json
import sys


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    d, out = sys.argv[1], sys.argv[2]
    edges = [int(e) for e in (sys.argv[3] if len(sys.argv) > 3 else "0,60,100,160,10000").split(",")]
    targets = json.load(open(f"{d}/test_targets_bop19.json"))
    scenes = {}
    buckets = [[] for _ in edges[:-1]]
    for t in targets:
        sid = t["scene_id"]
        if sid not in scenes:
            sc = f"{d}/test/{sid:06d}"
            scenes[sid] = (json.load(open(f"{sc}/scene_gt.json")), json.load(open(f"{sc}/scene_gt_info.json")))
        gt, info = (x[str(t["im_id"])] for x in scenes[sid])
        sides = [max(i["bbox_visib"][2], i["bbox_visib"][3]) for g, i in zip(gt, info) if g["obj_id"] == t["obj_id"]]
        side = max(sides, default=0)
        for b in range(len(edges) - 1):
            if edges[b] <= side < edges[b + 1]:
                buckets[b].append(t)
    for b, ts in enumerate(buckets):
        with open(f"{out}_{edges[b]}-{edges[b + 1]}.json", "w") as f:
            json.dump(ts, f)
        print(f"{edges[b]}-{edges[b + 1]} px: {len(ts)} targets, {sum(t['inst_count'] for t in ts)} instances")


if __name__ == "__main__":
    main()
