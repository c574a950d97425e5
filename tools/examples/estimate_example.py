"""Estimate the driller's pose in one LM-O frame with osop's Python module and draw it.

    PYTHONPATH=build/python python3 tools/examples/estimate_example.py [LMO_DIR] [OUT.png] [VIEWS INPLANE]
"""
import json
import pathlib
import sys

import numpy as np

import osop

lmo = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/lmo")
out = sys.argv[2] if len(sys.argv) > 2 else "driller_overlay.png"
views, inplane = (int(sys.argv[3]), int(sys.argv[4])) if len(sys.argv) > 4 else (2562, 6)  # the default bank
scene = lmo / "test" / "000002"

device = osop.Device()                      # lavapipe here; a GPU where there is one
networks = osop.Networks(device)            # the shipped weights and pretrained extractor
driller = osop.Object(networks, str(lmo / "models" / "obj_000008.ply"), views=views, inplane=inplane,
                      cache="driller.osop",  # onboarding is cached: later runs start at once
                      progress=lambda stage, done, total: print(f"\r{stage} {done}/{total}", end="", file=sys.stderr))
print(file=sys.stderr)

rgb = osop.read_image(str(scene / "rgb" / "000003.png"))  # uint8 H x W x 3 (any numpy image works)
K = np.array(json.loads((scene / "scene_camera.json").read_text())["3"]["cam_K"]).reshape(3, 3)
result = osop.Estimator(networks, hypotheses=1).estimate(driller, rgb, K)

for inst in result.instances:
    print(f"score {inst.score:.3f}  t = {np.round(inst.t, 1)} mm  bbox {inst.bbox}  {inst.mask.sum()} mask pixels")
print("seconds per stage:", {k: round(v, 3) for k, v in result.times.items() if not k.startswith("gpu")})

gt = next(g for g in json.loads((scene / "scene_gt.json").read_text())["3"] if g["obj_id"] == 8)
picture = osop.overlay(rgb, result, gt_R=np.reshape(gt["cam_R_m2c"], (3, 3)), gt_t=gt["cam_t_m2c"])
osop.write_image(out, picture)
print("wrote", out)
