# The Python module against the command line: the same LM-O frame through osop.Estimator and
# `osop estimate` gives the same poses; bad arrays raise ValueError naming the argument.
import json
import os
import subprocess

import numpy as np
import pytest

import osop

OSOP_CLI = os.environ.get("OSOP_CLI", "osop")
# Few templates keep onboarding short; the comparison holds at any count.
VIEWS, INPLANE = 42, 6


def lmo_frame(lmo, scene=2, image=3):
    cams = json.loads((lmo / "test" / f"{scene:06d}" / "scene_camera.json").read_text())
    K = np.array(cams[str(image)]["cam_K"], dtype=np.float64).reshape(3, 3)
    rgb_path = lmo / "test" / f"{scene:06d}" / "rgb" / f"{image:06d}.png"
    return rgb_path, K


def test_module_reports_devices():
    devs = osop.devices()
    assert devs and all({"index", "name", "driver"} <= set(d) for d in devs)


def test_estimate_equals_the_command_line(networks, lmo, work):
    rgb_path, K = lmo_frame(lmo)
    model = lmo / "models" / "obj_000008.ply"
    cache = work / "driller.osop"
    progress = []
    obj = osop.Object(networks, str(model), views=VIEWS, inplane=INPLANE, cache=str(cache),
                      progress=lambda stage, done, total: progress.append((stage, done, total)))
    assert obj.templates == VIEWS * INPLANE
    assert progress and progress[-1][1] == progress[-1][2], "onboarding reported no progress"
    rgb = osop.read_image(str(rgb_path))
    assert rgb.dtype == np.uint8 and rgb.shape == (480, 640, 3)
    res = osop.Estimator(networks).estimate(obj, rgb, K)
    assert set(res.times) >= {"stage1", "stage2", "stage3", "stage4", "total"}
    assert res.instances, "no instance of the driller found"

    out = work / "cli.json"
    k = f"{K[0, 0]},{K[1, 1]},{K[0, 2]},{K[1, 2]}"
    subprocess.run([OSOP_CLI, "estimate", "--model", str(model), "--rgb", str(rgb_path), "--K", k, "--views", str(VIEWS),
                    "--inplane", str(INPLANE), "--cache", str(cache), "--out", str(out)], check=True, capture_output=True)
    cli = json.loads(out.read_text())["instances"]
    assert len(cli) == len(res.instances)
    for c, p in zip(cli, res.instances):
        # Both print the engine's doubles; the JSON's are rounded to 17 digits at most.
        np.testing.assert_allclose(np.array(c["R"]).reshape(3, 3), p.R, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.array(c["t_mm"]), p.t, rtol=0, atol=1e-6)
        assert c["score"] == pytest.approx(p.score, abs=1e-12)
        assert c["bbox"] == list(p.bbox) and c["pose_bbox"] == list(p.pose_bbox) and c["template"] == p.template
        assert c["visible_bbox"] == list(p.visible_bbox)
        assert c["edge_fit"] == pytest.approx(p.edge_fit, abs=1e-12) and 0 <= p.edge_fit <= 1
        assert c["contour_refined"] == p.contour_refined and isinstance(p.contour_refined, bool)
        assert c["region_fit"] == pytest.approx(p.region_fit, abs=1e-12) and 0 <= p.region_fit <= 0.7

    inst = res.instances[0]
    assert inst.R.shape == (3, 3) and inst.t.shape == (3,)
    np.testing.assert_allclose(inst.R @ inst.R.T, np.eye(3), atol=1e-9)
    assert inst.mask.shape == (480, 640) and inst.mask.dtype == np.bool_
    x, y, w, h = inst.bbox
    ys, xs = np.nonzero(inst.mask)
    assert ys.size > 0 and xs.min() >= x and xs.max() < x + w and ys.min() >= y and ys.max() < y + h
    px, py, pw, ph = inst.pose_bbox  # the model projected at the pose, inside the image
    assert pw > 0 and ph > 0 and px >= 0 and py >= 0 and px + pw <= 640 and py + ph <= 480

    pic = osop.overlay(rgb, res)
    assert pic.dtype == np.uint8 and pic.shape[0] == 480 and pic.shape[1] >= 640
    osop.write_image(str(work / "overlay.png"), pic)
    assert (work / "overlay.png").stat().st_size > 1000


def test_depth_runs_kabsch_and_checks_its_shape(networks, lmo, work):
    rgb_path, K = lmo_frame(lmo)
    model = lmo / "models" / "obj_000008.ply"
    obj = osop.Object(networks, str(model), views=VIEWS, inplane=INPLANE, cache=str(work / "driller.osop"))
    rgb = osop.read_image(str(rgb_path))
    depth = osop.read_depth(str(lmo / "test" / "000002" / "depth" / "000003.png"), 640, 480)
    assert depth.dtype == np.float32 and depth.shape == (480, 640)
    res = osop.Estimator(networks).estimate(obj, rgb, K, depth=depth)
    assert res.instances and np.all(np.isfinite(res.instances[0].t))
    with pytest.raises(ValueError, match="depth"):
        osop.Estimator(networks).estimate(obj, rgb, K, depth=depth[:, :320])
    with pytest.raises(ValueError, match="depth"):
        osop.Estimator(networks).estimate(obj, rgb, K, depth=depth.astype(np.float64))


@pytest.fixture(scope="module")
def small_object(networks, work):
    # The bundled demo object (no real data needed).
    model = os.path.join(os.path.dirname(__file__), "..", "..", "assets", "demo", "demo_object.obj")
    return osop.Object(networks, model, views=12, inplane=4, cache=str(work / "demo.osop"))


K_OK = np.array([[572.4, 0, 325.3], [0, 573.6, 242.0], [0, 0, 1]])


@pytest.mark.parametrize("rgb, message", [
    (np.zeros((480, 640, 3), np.float32), "rgb: expected dtype uint8"),
    (np.zeros((480, 640), np.uint8), r"rgb: expected shape \(H, W, 3\)"),
    (np.zeros((480, 640, 4), np.uint8), r"rgb: expected shape \(H, W, 3\)"),
    (np.zeros((640, 480, 3), np.uint8).transpose(1, 0, 2), "rgb: expected a C-contiguous array"),
])
def test_bad_images_raise_value_error_naming_rgb(networks, small_object, rgb, message):
    with pytest.raises(ValueError, match=message):
        osop.Estimator(networks).estimate(small_object, rgb, K_OK)


@pytest.mark.parametrize("K, message", [
    (np.eye(4), "K: expected a 3 x 3"),
    (np.array([[572.4, 0, 325.3], [0, 573.6, 242.0], [0, 0, 2]]), "K: expected"),
    (np.array([[-1.0, 0, 325.3], [0, 573.6, 242.0], [0, 0, 1]]), "K: "),
    (np.array([[572.4, 0, 9000], [0, 573.6, 242.0], [0, 0, 1]]), "K: "),
    (np.array([["a", "b", "c"]] * 3), "K: expected a real dtype"),
])
def test_bad_intrinsics_raise_value_error_naming_K(networks, small_object, K, message):
    with pytest.raises(ValueError, match=message):
        osop.Estimator(networks).estimate(small_object, np.zeros((480, 640, 3), np.uint8), K)


def test_bad_settings_raise_value_error(networks):
    with pytest.raises(ValueError, match="rgb_pose must be one of"):
        osop.Estimator(networks, rgb_pose="magic")
    with pytest.raises(ValueError, match="hypotheses"):
        osop.Estimator(networks, hypotheses=-1)  # 0 is auto
    with pytest.raises(ValueError, match="hypotheses"):
        osop.Estimator(networks, hypotheses=101)
    with pytest.raises(ValueError, match="query_rotations"):
        osop.Estimator(networks, query_rotations=-1)  # 0 is auto
    with pytest.raises(ValueError, match="query_rotations"):
        osop.Estimator(networks, query_rotations=13)
    with pytest.raises(ValueError, match="stage1_third_scale"):
        osop.Estimator(networks, stage1_third_scale=-0.5)  # -1 is auto, 0 none
    with pytest.raises(ValueError, match="reframe"):
        osop.Estimator(networks, reframe=-2)  # -1 is auto
    with pytest.raises(ValueError, match="reframe"):
        osop.Estimator(networks, reframe=5)
    with pytest.raises(ValueError, match="colour_weight"):
        osop.Estimator(networks, colour_weight=-0.5)
    with pytest.raises(ValueError, match="rgb_distance_scale"):
        osop.Estimator(networks, rgb_distance_scale=0.1)
    with pytest.raises(ValueError, match="merge_gap"):
        osop.Estimator(networks, merge_gap=-0.5)
    with pytest.raises(ValueError, match="needs a second stage-1 pass"):
        osop.Estimator(networks, stage1_second_scale=0, stage1_third_scale=0.25)
    with pytest.raises(ValueError, match="stage1_third_grows_from must be in"):
        osop.Estimator(networks, stage1_third_scale=0.75, stage1_third_grows_from=-1)
    with pytest.raises(ValueError, match="needs a third stage-1 pass"):
        osop.Estimator(networks, stage1_third_grows_from=80)
    with pytest.raises(ValueError, match="contour_refine must be in"):
        osop.Estimator(networks, contour_refine=9)


def test_icp_without_depth_is_refused(networks, small_object):
    with pytest.raises(ValueError, match="icp: refines with the depth map"):
        osop.Estimator(networks, icp=True).estimate(small_object, np.zeros((480, 640, 3), np.uint8), K_OK)


def test_missing_model_names_the_file(networks, work):
    with pytest.raises(RuntimeError, match="nope.ply"):
        osop.Object(networks, str(work / "nope.ply"), views=12, inplane=4, cache="")


def test_progress_callback_errors_propagate(networks, work):
    model = os.path.join(os.path.dirname(__file__), "..", "..", "assets", "demo", "demo_object.obj")

    def stop(stage, done, total):
        raise KeyboardInterrupt("stop onboarding")

    with pytest.raises(KeyboardInterrupt, match="stop onboarding"):
        osop.Object(networks, model, views=12, inplane=4, cache=str(work / "stopped.osop"), progress=stop)
    assert not (work / "stopped.osop" / "templates.osopbank").exists(), "a half-made cache was written"


def test_eval_bop_equals_the_command_line(lmo, work):
    # A results CSV of two poses (the GT of one target and a wrong one), scored both ways.
    gt = json.loads((lmo / "test" / "000002" / "scene_gt.json").read_text())["3"]
    g = next(a for a in gt if a["obj_id"] == 8)
    u, _, vt = np.linalg.svd(np.array(g["cam_R_m2c"]).reshape(3, 3))  # LM-O's GT is orthonormal to 2e-3 only
    R = " ".join(repr(v) for v in (u @ vt).ravel())
    t = " ".join(str(v) for v in g["cam_t_m2c"])
    csv = work / "results.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n"
                   f"2,3,8,0.9,{R},{t},1.0\n"
                   f"2,3,1,0.5,1 0 0 0 1 0 0 0 1,0 0 1000,1.0\n")
    scores = osop.eval_bop(str(lmo), str(csv))
    cli = json.loads(subprocess.run([OSOP_CLI, "eval", "--dataset", str(lmo), "--results", str(csv), "--json"], check=True,
                                    capture_output=True, text=True).stdout)
    assert scores == cli
    assert scores["per_object"]["8"]["add_s_correct"][0] == 1
    with pytest.raises(RuntimeError, match="missing.csv"):
        osop.eval_bop(str(lmo), str(work / "missing.csv"))


def test_the_documented_example_runs(lmo, work):
    # docs/python.md shows tools/examples/estimate_example.py; it must keep working.
    import sys
    example = os.path.join(os.path.dirname(__file__), "..", "..", "tools", "examples", "estimate_example.py")
    out = work / "example_overlay.png"
    run = subprocess.run([sys.executable, example, str(lmo), str(out), str(VIEWS), str(INPLANE)], cwd=work, capture_output=True,
                         text=True, env=dict(os.environ))
    assert run.returncode == 0, run.stderr
    assert "wrote" in run.stdout and out.stat().st_size > 1000


def test_threads_take_turns_and_agree(networks, lmo, work):
    # Estimates release the GIL; calls from several threads queue on the networks and give
    # what one thread gets.
    import threading
    rgb_path, K = lmo_frame(lmo)
    obj = osop.Object(networks, str(lmo / "models" / "obj_000008.ply"), views=VIEWS, inplane=INPLANE, cache=str(work / "driller.osop"))
    rgb = osop.read_image(str(rgb_path))
    est = osop.Estimator(networks)
    want = [(i.t.copy(), i.score) for i in est.estimate(obj, rgb, K).instances]
    got = [None] * 3

    def run(k):
        got[k] = [(i.t.copy(), i.score) for i in est.estimate(obj, rgb, K).instances]

    threads = [threading.Thread(target=run, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g in got:
        assert len(g) == len(want)
        for (t, s), (t0, s0) in zip(g, want):
            np.testing.assert_array_equal(t, t0)
            assert s == s0
