"""Where wrong outputs fall (synth wrong-report), the estimator's size model, and the real-stream converter."""

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from posebop.formats.sidecar import Sidecar, SidecarFrames, read_sidecar, sidecar_path, write_sidecar
from posebop.models import ModelInfo
from posebop.results import Estimate, read_results, write_results
from research.real_streams import convert_stream
from synth.cli import main as synth_main
from synth.measure.dataset import measure_dataset
from synth.measure.profile import load_profile
from synth.measure.simulator import OK, FrameInput, SceneSimulator, size_multiplier
from synth.measure.wrong_outputs import (
    FLIP,
    GROSS_POSE,
    NOT_IN_SCENE,
    WRONG_LABEL,
    classify,
    label_against_gt,
    label_against_median,
    wrong_report,
)

REAL_STATIC = Path(__file__).resolve().parents[3] / "shared/reference/authors-temporal-pose/robotic_experiment/" \
                                                    "ros_cosy_tracking/data"
K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _rot(deg, axis=(0, 0, 1)):
    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float)).as_matrix()


def test_classify_names_each_kind():
    same_t, same_R = np.array([[0.0, 0.0, 0.5]]), np.eye(3)[None]
    other = np.array([[0.2, 0.0, 0.5]])
    assert classify(np.array([0.01, 0, 0.5]), _rot(10), same_t, same_R, other, True) == (OK, 0)
    assert classify(np.array([0.01, 0, 0.5]), _rot(180), same_t, same_R, other, True) == (FLIP, 0)
    assert classify(np.array([0.2, 0.01, 0.5]), np.eye(3), same_t, same_R, other, True)[0] == WRONG_LABEL
    assert classify(np.array([0.0, 0.0, 0.8]), np.eye(3), same_t, same_R, other, True)[0] == GROSS_POSE
    assert classify(np.array([0.0, 0.0, 0.5]), np.eye(3), np.zeros((0, 3)), np.zeros((0, 3, 3)), other,
                    False) == (NOT_IN_SCENE, -1)


def _frame(im_id, px, visib=1.0):
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.02, 0.5]
    return FrameInput(im_id, T[None], np.array([1]), np.array([visib]), np.array([float(px)]), np.zeros(1),
                      np.array([[10, 10, 50, 50]]), np.zeros(1), False, K, 640, 480)


def _kinds(profile, px, pixel_scale, seeds=range(300)):
    infos = {i: ModelInfo(i, 0.1, np.full(3, -0.03), np.full(3, 0.06)) for i in (1, 2, 3)}
    out = []
    for s in seeds:
        sim = SceneSimulator(profile, infos, np.random.default_rng(s), pixel_scale=pixel_scale)
        dets = [d for d in sim.frame(_frame(0, px)) if d.gt_id == 0 and d.obj_id == 1]
        out.append(dets[0].error if dets else -1)
    return np.array(out)


def test_bundled_profile_is_wrong_mostly_on_objects_with_few_pixels():
    p = load_profile("cosypose", ["detection.p_max=1.0", "detection.px_mid=1.0", "false_positives.spurious_rate=0"])
    small, large = _kinds(p, 1500, 7500.0), _kinds(p, 30000, 7500.0)
    assert np.mean(small[small >= 0] != OK) > 0.5  # far below the pixel scale: mostly gross
    assert np.mean(large[large >= 0] != OK) < 0.06  # well above it: the floor
    # relative to the dataset's pixel scale: the same object at twice the scale has the same fate, draw for draw
    assert np.array_equal(_kinds(p, 1500, 7500.0), _kinds(p, 3000, 15000.0))
    # and the profile without a size model is wrong alike at every size
    u = load_profile("cosypose-uniform", ["detection.p_max=1.0", "detection.px_mid=1.0",
                                          "false_positives.spurious_rate=0"])
    assert not u.size.enabled
    a, b = _kinds(u, 1500, 7500.0), _kinds(u, 30000, 7500.0)
    assert abs(np.mean(a != OK) - np.mean(b != OK)) < 0.08


def test_size_multiplier_is_a_logistic_step_in_log_pixels():
    m = load_profile("cosypose").size
    mid = m.px_mid * 7500.0
    assert size_multiplier(m, mid, 7500.0) == pytest.approx(m.floor + (1 - m.floor) / 2)
    assert size_multiplier(m, 1.0, 7500.0) == pytest.approx(1.0, abs=1e-6)
    assert size_multiplier(m, 1e7, 7500.0) == pytest.approx(m.floor, abs=1e-6)
    assert size_multiplier(load_profile("cosypose-uniform").size, 10.0, 7500.0) == 1.0


def test_report_against_gt_agrees_with_what_the_simulator_did(tiny_dataset, tmp_path):
    # many gross errors of every kind, so that the tiny scene has some of each
    p = load_profile("cosypose", ["size.enabled=false", "gross.flip.fraction=0.3", "gross.depth.fraction=0.3",
                                  "false_positives.spurious_rate=2", "false_positives.wrong_label.fraction=0.2"])
    r = measure_dataset(tiny_dataset, p, tmp_path, seed=1, progress=False)
    rep = wrong_report(r.csv, tiny_dataset)
    f = rep["figures"]
    assert rep["reference"] == "gt" and f["estimates"] == r.rows
    assert sum(f["kinds"].values()) == pytest.approx(1.0)
    assert len(f["quintile_rates"]) == 5 and len(f["px_bins"]) == 8 and f["visib_bins"]
    est, _ = read_results(r.csv)
    lab = label_against_gt(tiny_dataset, est)
    sim = np.array(json.loads(sidecar_path(r.csv).read_text())["sim"]["error"])
    assert {"flip", "depth", "spurious", "wrong_label"} <= set(sim)
    # what the simulator made gross is wrong by the report; what it left alone is right (small noise)
    assert np.all(lab.kind[np.isin(sim, ["flip", "depth", "wrong_label"])] != OK)
    assert np.all(lab.kind[sim == "ok"] == OK)
    assert np.mean(lab.kind[sim == "spurious"] == NOT_IN_SCENE) > 0.5


def _static_stream(tmp_path) -> Path:
    """Two still instances seen for 40 frames by a camera that turns; instance A flips on frames 10-14, a label
    that is not in the scene appears on frames 30-31."""
    est, n_px, frames = [], [], []
    A, B = np.eye(4), np.eye(4)
    A[:3, 3], B[:3, 3] = [0.0, 0.0, 0.0], [0.3, 0.0, 0.0]
    for k in range(40):
        T_wc = np.eye(4)
        T_wc[:3, :3] = _rot(k, (0, 1, 0))
        T_wc[:3, 3] = [0.0, 0.0, -0.6]
        frames.append(T_wc)
        T_cw = np.linalg.inv(T_wc)
        a = T_cw @ A
        if 10 <= k < 15:
            a[:3, :3] = a[:3, :3] @ _rot(180, (1, 0, 0))
        est.append(Estimate(0, k + 1, 3, 1.0, a))
        n_px.append(1000.0 if 10 <= k < 15 else 8000.0)
        est.append(Estimate(0, k + 1, 7, 1.0, T_cw @ B))
        n_px.append(9000.0)
        if k in (30, 31):
            est.append(Estimate(0, k + 1, 20, 1.0, T_cw @ B))
            n_px.append(500.0)
    csv = tmp_path / "cosypose_Stream-test.csv"
    write_results(csv, est)
    write_sidecar(sidecar_path(csv), Sidecar(n_px=np.array(n_px), frames={0: SidecarFrames(
        np.arange(1, 41), np.arange(40) / 30.0, np.array(frames))}))
    return csv


def test_median_reference_finds_instances_flips_and_hallucinations(tmp_path):
    csv = _static_stream(tmp_path)
    rep = wrong_report(csv)
    f = rep["figures"]
    assert rep["reference"] == "median" and f["estimates"] == 82
    assert f["kinds"]["flip"] == pytest.approx(5 / 82) and f["kinds"]["not_in_scene"] == pytest.approx(2 / 82)
    assert f["kinds"]["gross_pose"] == 0 and f["kinds"]["wrong_label"] == 0
    # every wrong estimate has few pixels: the smallest quintile holds them all
    assert f["drop_smallest_quintile_removes"] == pytest.approx(1.0)
    p = f["persistence"]
    # flip run 10-14: 4 wrong -> wrong pairs and 14 -> 15 wrong -> right; the hallucination 30 -> 31 (frame 32 has
    # no estimate on its track, so no pair)
    assert p["p_wrong_given_wrong"] == pytest.approx(5 / 6) and p["longest_run"] == 5
    assert p["run_shares"]["4-10"] == pytest.approx(5 / 7) and p["run_shares"]["2-3"] == pytest.approx(2 / 7)
    est, _ = read_results(csv)
    poses = read_sidecar(sidecar_path(csv)).frames[0].T_wc
    lab = label_against_median(est, {(0, k + 1): T for k, T in enumerate(poses)})
    assert (lab.kind == FLIP).sum() == 5


def test_wrong_report_cli_refuses_bad_input(tmp_path, capsys):
    csv = _static_stream(tmp_path)
    assert synth_main(["wrong-report", str(csv), "--reference", "gt"]) == 2
    assert "--dataset" in capsys.readouterr().err
    sidecar_path(csv).unlink()
    assert synth_main(["wrong-report", str(csv)]) == 2
    assert "sidecar.json: missing" in capsys.readouterr().err
    assert synth_main(["wrong-report", str(csv), "--min-support", "0"]) == 2


def _fake_stream(folder: Path) -> Path:
    folder.mkdir()
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.5]
    preds = [{"Corn": [T, T]}, {"Tuna": [T]}]
    counts = [{"Corn": [5000, 1200]}, {"Tuna": [300]}]
    (folder / "frames_prediction.p").write_bytes(pickle.dumps(preds))
    (folder / "frames_px_counts.p").write_bytes(pickle.dumps(counts))
    cam = {str(k): {"cam_K": K.reshape(-1).tolist(), "cam_R_w2c": np.eye(3).reshape(-1).tolist(),
                    "cam_t_w2c": [0.0, 0.0, 100.0 * k], "depth_scale": 0.1} for k in (1, 2)}
    (folder / "scene_camera.json").write_text(json.dumps(cam))
    return folder


def test_converter_writes_a_csv_and_sidecar_the_tools_read(tmp_path):
    out = tmp_path / "out" / "cosypose_Real-test.csv"
    assert convert_stream(_fake_stream(tmp_path / "s"), out) == 3
    est, rep = read_results(out)
    assert [e.obj_id for e in est] == [7, 7, 27]  # Corn, Corn, Tuna: alphabetical HOPE ids
    assert [e.im_id for e in est] == [1, 1, 2]
    side = read_sidecar(sidecar_path(out), n_rows=3)
    assert side.n_px.tolist() == [5000.0, 1200.0, 300.0]
    assert np.allclose(side.frames[0].T_wc[1][:3, 3], [0.0, 0.0, -0.2])  # camera 200 mm behind the origin


def test_converter_refuses_a_folder_that_is_not_a_stream(tmp_path, capsys):
    from research.real_streams import main

    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), "--out", str(tmp_path / "cosypose_X-test.csv")]) == 2
    assert "frames_prediction.p: missing" in capsys.readouterr().err


@pytest.mark.skipif(not REAL_STATIC.is_dir(), reason="the authors' real streams are not beside this checkout")
def test_real_static_stream_gives_the_published_figures(tmp_path):
    out = tmp_path / "cosypose_RealStatic-test.csv"
    assert convert_stream(REAL_STATIC, out) == 2566
    f = wrong_report(out)["figures"]
    assert np.round(f["quintile_rates"], 2).tolist() == [0.48, 0.05, 0.05, 0.04, 0.02]
    assert f["drop_smallest_quintile_removes"] == pytest.approx(0.75, abs=0.005)
    assert f["kinds"]["not_in_scene"] == pytest.approx(0.013, abs=0.0005)
