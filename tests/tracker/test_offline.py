"""``tracker run`` and ``tracker replay`` end to end on a tiny BOP dataset written with the bop writers."""

import h5py
import numpy as np
import trimesh

from posebop.layout import DatasetLayout
from posebop.models import ModelInfo, write_models_info
from posebop.results import Estimate, read_results, write_results
from posebop.scene import CameraFrame, CameraIntrinsics, GtPose, write_camera_json, write_scene_camera, write_scene_gt
from posecore.geometry import invert, se3_exp
from tests.tracker.helpers import noisy
from tracker.cli import main

K = np.array([[614.193, 0, 326.268], [0, 614.193, 238.851], [0, 0, 1.0]])


def make_dataset(root, n_frames=20, seed=0):
    rng = np.random.default_rng(seed)
    lay = DatasetLayout(root)
    lay.models_dir.mkdir(parents=True)
    write_camera_json(lay.camera_json, CameraIntrinsics(640, 480, K[0, 0], K[1, 1], K[0, 2], K[1, 2], 1.0))
    box = trimesh.creation.box(extents=[100.0, 60.0, 40.0])  # mm
    box.export(lay.models_dir / "obj_000001.ply")
    ext = np.array([0.1, 0.06, 0.04])
    write_models_info(lay.models_dir / "models_info.json",
                      {1: ModelInfo(1, float(np.linalg.norm(ext)), -ext / 2, ext)})
    lay.scene_dir(0).mkdir(parents=True)
    T_wo = se3_exp(np.r_[0.1, 0.2, 0.3, 0.0, 0.0, 0.0])
    T_wo[:3, 3] = [0.0, 0.0, 0.0]
    cams, gt, ests = {}, {}, []
    for k in range(n_frames):
        T_wc = se3_exp(np.r_[0.0, 0.02 * k, 0.0, 0.0, 0.0, 0.0])
        T_wc[:3, 3] = [0.01 * k, 0.0, -0.6]
        T_co = invert(T_wc) @ T_wo
        cams[k] = CameraFrame(K, 1.0, invert(T_wc))
        gt[k] = [GtPose(1, T_co)]
        if k != 7:  # one frame without a detection
            ests.append(Estimate(0, k, 1, 0.9, noisy(T_co, 40000.0, rng), 0.01))
    write_scene_camera(lay.scene_file(0, "scene_camera.json"), cams)
    write_scene_gt(lay.scene_file(0, "scene_gt.json"), gt)
    det_csv = root / "cosy_synth-test.csv"
    write_results(det_csv, ests)
    return lay, det_csv, gt


def test_tracker_run_writes_bop_results_and_trajectories(tmp_path, capsys):
    lay, det_csv, gt = make_dataset(tmp_path / "ds")
    out = tmp_path / "tracked_synth-test.csv"
    assert main(["run", str(lay.root), "--detections", str(det_csv), "--preset", "const-pose-recall",
                 "--out", str(out)]) == 0
    rows, report = read_results(out)
    assert report.skipped == 0 and rows
    ims = {r.im_id for r in rows}
    assert 7 in ims  # the frame without a detection is filled by the track
    for r in rows:
        assert 0 < r.score <= 1 and r.time > 0
        assert np.linalg.norm(r.T_co[:3, 3] - gt[r.im_id][0].T_co[:3, 3]) < 0.05
    with h5py.File(out.with_suffix(".h5")) as h5:
        tracks = [k for k in h5["scene_000000"] if k.startswith("track_")]
        assert tracks
        g = h5["scene_000000"][tracks[0]]
        n = len(g["im_id"])
        assert g["T_wo"].shape == (n, 4, 4) and g["cov"].shape == (n, 6, 6) and g["valid"].shape == (n,)
        assert g.attrs["obj_id"] == 1
    assert "frames" in capsys.readouterr().out


def test_tracker_replay_and_presets(tmp_path, capsys):
    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=10)
    assert main(["replay", str(lay.root), "--detections", str(tmp_path / "ds"), "--preset",
                 "const-velocity-recall", "--speed", "3"]) == 0
    out = capsys.readouterr().out
    assert "predict" in out and "update" in out
    assert main(["presets"]) == 0
    assert "short-horizon" in capsys.readouterr().out


def test_tracker_package_imports_without_mujoco():
    import subprocess
    import sys

    code = ("import sys; sys.modules['mujoco'] = None; import tracker, tracker.cli, tracker.offline, "
            "tracker.replay; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(__import__('pathlib')
                       .Path(__file__).resolve().parents[2]))
    assert r.stdout.strip() == "ok", r.stderr


def test_scene_instances_keep_as_many_tracks_per_object_as_the_scene_holds(tmp_path, capsys):
    from posebop.scene import Target, write_targets
    from research.fronts import limit_results

    lay, det_csv, gt = make_dataset(tmp_path / "ds")
    rows, _ = read_results(det_csv)
    rng = np.random.default_rng(1)
    for k in range(8, 16):  # a run of gross errors at the wrong depth on the same view ray: a second track
        T = gt[k][0].T_co.copy()
        T[:3, 3] *= 1.3
        rows.append(Estimate(0, k, 1, 0.9, noisy(T, 40000.0, rng), 0.01))
    write_results(det_csv, sorted(rows, key=lambda e: e.im_id))
    plain, told = tmp_path / "plain_synth-test.csv", tmp_path / "told_synth-test.csv"
    args = ["run", str(lay.root), "--detections", str(det_csv), "--preset", "const-pose-recall"]
    assert main([*args, "--out", str(plain)]) == 0
    assert main([*args, "--out", str(told), "--scene-instances"]) == 2  # no targets list yet
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "test_targets_bop19.json" in err[0] and not told.exists()
    write_targets(lay.targets_json, [Target(0, k, 1, 1) for k in range(20)])
    assert main([*args, "--out", str(told), "--scene-instances"]) == 0
    plain_rows, told_rows = read_results(plain)[0], read_results(told)[0]
    per_image = {}
    for r in plain_rows:
        per_image[r.im_id] = per_image.get(r.im_id, 0) + 1
    assert max(per_image.values()) == 2  # without the count the wrong track is output beside the right one
    assert len({r.im_id for r in told_rows}) == len(told_rows) == len(per_image)  # one per image with it
    for r in told_rows:  # the right track kept: the one nearer the truth
        assert np.linalg.norm(r.T_co[:3, 3] - gt[r.im_id][0].T_co[:3, 3]) < 0.05
    # the research harness's limit on a results list is the tracker's rule (its score order)
    kept = limit_results(plain_rows, {0: {1: 1}})
    assert [(r.im_id, r.score) for r in kept] == [(r.im_id, r.score) for r in told_rows]
    # an object the scene does not hold is not output
    write_targets(lay.targets_json, [Target(0, k, 2, 1) for k in range(20)])
    told.unlink()
    assert main([*args, "--out", str(told), "--scene-instances"]) == 0
    assert read_results(told)[0] == []
