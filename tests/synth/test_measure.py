"""``synth measure``: the simulated estimator's error model, determinism, bad input, and the sidecar reader."""

import json
import shutil

import numpy as np
import pytest

from posecore.errors import ConfigError
from posecore.geometry import ray_frame
from synth.cli import main as synth_main
from synth.measure import load_profile, measure_dataset
from synth.measure.profile import Profile
from synth.measure.simulator import OK, FrameInput, SceneSimulator, object_shape
from tests.synth.conftest import tiny_config
from tracker.measurements import read_measurements

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from synth.generate import generate_dataset

    out = tmp_path_factory.mktemp("tinym") / "Tiny"
    generate_dataset(tiny_config("scene.frames=8"), out, workers=1, progress=False)
    return out


def _clean_profile(**kw) -> Profile:
    """The frame-process profile (the previous default) without gross errors or false positives."""
    return load_profile("cosypose-ar1", ["gross.flip.fraction=0", "gross.depth.fraction=0",
                                         "gross.confusion.fraction=0", "false_positives.wrong_label.fraction=0",
                                         "false_positives.spurious_rate=0", *[f"{k}={v}" for k, v in kw.items()]])


def _frame(im_id, T_co, px, visib=1.0, blurred=False, obj_ids=None):
    n = len(T_co)
    return FrameInput(im_id, np.array(T_co), np.array(obj_ids or [1] * n), np.full(n, visib, float),
                      np.full(n, float(px)), np.zeros(n), np.tile([10, 10, 50, 50], (n, 1)), np.zeros(n), blurred,
                      K, 640, 480)


def _pose(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def _sim(profile, seed=0):
    from posebop.models import ModelInfo

    infos = {i: ModelInfo(i, 0.1, np.full(3, -0.03), np.full(3, 0.06)) for i in (1, 2)}
    return SceneSimulator(profile, infos, np.random.default_rng(seed))


def _errors_in_ray_frame(px, n_frames=3000):
    """Translation errors (C') of one object seen off-axis for n_frames (correlation 0: independent draws)."""
    sim = _sim(_clean_profile(**{"noise.correlation": 0.0, "detection.p_max": 1.0}))
    T = _pose(0.15, -0.1, 0.6)
    errs = []
    for k in range(n_frames):
        for d in sim.frame(_frame(k, [T], px)):
            errs.append(ray_frame(T[:3, 3]).T @ (d.T_co[:3, 3] - T[:3, 3]))
    return np.array(errs)


def test_errors_larger_along_the_ray_and_shrink_with_pixels():
    small, large = _errors_in_ray_frame(2000), _errors_in_ray_frame(60000)
    s_small, s_large = small.std(axis=0), large.std(axis=0)
    assert s_small[2] > 4 * s_small[0] and s_small[2] > 4 * s_small[1]  # z (along the ray) dominates
    assert np.all(s_large < 0.6 * s_small)
    p = _clean_profile()
    expect_z = p.noise.z.scale * p.noise.z.a * np.exp(-p.noise.z.b * 2000)
    assert s_small[2] == pytest.approx(expect_z, rel=0.1)


def test_errors_are_correlated_in_time():
    sim = _sim(_clean_profile(**{"detection.p_max": 1.0}))
    T = _pose(0.0, 0.05, 0.5)
    z = np.array([d.T_co[2, 3] - 0.5 for k in range(2000) for d in sim.frame(_frame(k, [T], 5000))])
    r1 = np.corrcoef(z[:-1], z[1:])[0, 1]
    assert r1 == pytest.approx(0.9, abs=0.05)


def _spinning(k: int, deg_per_frame: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = _pose(0.0, 0.05, 0.5)
    T[:3, :3] = Rotation.from_rotvec([0.0, 0.0, np.radians(deg_per_frame * k)]).as_matrix()
    return T


def test_view_change_decorrelates_errors_and_shortens_gross_stretches():
    # temporal.view_deg: errors persist while the view stays, decorrelate as the object turns
    def run(view_deg, deg_per_frame, n=3000, **kw):
        sim = _sim(load_profile("cosypose-ar1", ["detection.p_max=1.0", f"temporal.view_deg={view_deg}",
                                                 *[f"{k}={v}" for k, v in kw.items()]]))
        return [sim.frame(_frame(k, [_spinning(k, deg_per_frame)], 5000)) for k in range(n)]

    def depth_errors(frames):
        return np.array([d.T_co[2, 3] - 0.5 for dets in frames for d in dets if d.gt_id == 0 and d.obj_id == 1])

    clean = {"gross.flip.fraction": 0, "gross.depth.fraction": 0, "gross.confusion.fraction": 0,
             "false_positives.wrong_label.fraction": 0, "false_positives.spurious_rate": 0,
             "detection.correlation": 0}
    z_still, z_off, z_turn = (depth_errors(run(v, d, **clean)) for v, d in ((5.0, 0.0), (0.0, 5.0), (5.0, 5.0)))
    r1 = [np.corrcoef(z[:-1], z[1:])[0, 1] for z in (z_still, z_off, z_turn)]
    assert r1[0] == pytest.approx(0.9, abs=0.05) and r1[1] == pytest.approx(0.9, abs=0.05)
    assert r1[2] == pytest.approx(0.9 * np.exp(-1.0), abs=0.07)  # 5 deg per frame at view_deg 5
    assert np.std(z_turn) == pytest.approx(np.std(z_off), rel=0.1)  # marginal sigmas unchanged

    def flip_runs(frames):
        kinds = np.array([next((d.error for d in dets if d.gt_id == 0 and d.obj_id == 1), -1) for dets in frames])
        flips = (kinds[kinds >= 0] != OK).astype(int)
        return flips.mean(), np.diff(np.flatnonzero(np.diff(np.r_[0, flips, 0])))[::2].mean()

    gross = {"gross.flip.fraction": 0.3, "gross.flip.mean_frames": 20, "gross.depth.fraction": 0,
             "gross.confusion.fraction": 0}
    (f_still, len_still), (f_turn, len_turn) = flip_runs(run(5.0, 0.0, **gross)), flip_runs(run(5.0, 5.0, **gross))
    assert len_still > 10 and len_turn < 0.3 * len_still
    assert f_turn == pytest.approx(f_still, abs=0.1)  # the stationary fraction stays


def test_no_detection_when_fully_occluded_and_fewer_on_blurred_frames():
    sim = _sim(_clean_profile())
    T = _pose(0.0, 0.0, 0.5)
    assert not any(sim.frame(_frame(k, [T], 0, visib=0.0)) for k in range(300))
    sim = _sim(_clean_profile(**{"detection.correlation": 0.0}))
    sharp = sum(len(sim.frame(_frame(k, [T], 8000))) for k in range(1500))
    blurred = sum(len(sim.frame(_frame(k, [T], 8000, blurred=True))) for k in range(1500))
    assert blurred < 0.8 * sharp
    assert sharp == pytest.approx(1500 * sim.detection_probability(_frame(0, [T], 8000), 0), rel=0.1)


def test_gross_errors_persist_and_false_positives_appear():
    p = load_profile("cosypose-ar1", ["gross.flip.fraction=0.3", "gross.flip.mean_frames=20",
                                      "false_positives.spurious_rate=1.0", "detection.p_max=1.0"])
    sim = _sim(p)
    T = _pose(0.0, 0.0, 0.5)
    kinds = []
    spurious = 0
    for k in range(1000):
        dets = sim.frame(_frame(k, [T], 8000))
        own = [d for d in dets if d.gt_id == 0 and d.obj_id == 1]
        kinds.append(own[0].error if own else -1)
        spurious += sum(d.gt_id == -1 for d in dets)
    kinds = np.array(kinds)
    flips = kinds[kinds >= 0] != OK
    assert 0.1 < flips.mean() < 0.6
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, flips.astype(int), 0])))[::2]
    assert runs.mean() > 5  # stretches, not isolated frames
    assert 700 < spurious < 1300
    assert object_shape(1, None).kind == "revolution" and object_shape(3, None).kind == "box"  # HOPE can / box


def test_measure_dataset_deterministic_and_sidecar(tiny, tmp_path):
    r1 = measure_dataset(tiny, load_profile(), tmp_path / "a", seed=5, progress=False)
    r2 = measure_dataset(tiny, load_profile(), tmp_path / "b", seed=5, progress=False)
    r3 = measure_dataset(tiny, load_profile(), tmp_path / "c", seed=6, progress=False)
    assert r1.csv.name == "cosypose_Tiny-test.csv" and r1.rows > 0
    assert r1.csv.read_bytes() == r2.csv.read_bytes()
    assert r1.sidecar.read_bytes() == r2.sidecar.read_bytes()
    assert r1.csv.read_bytes() != r3.csv.read_bytes()
    side = json.loads(r1.sidecar.read_text())
    assert len(side["columns"]["n_px"]) == r1.rows == len(side["columns"]["bbox"]) == len(side["columns"]["t"])
    # the tracker's reader uses the sidecar: n_px, t and the measured camera pose
    import h5py

    frames, rep = read_measurements(tiny, r1.csv)
    assert rep.with_sidecar == [r1.csv]
    with h5py.File(tiny / "test" / "000000" / "scene_extra.h5") as h5:
        T_meas, ts = h5["T_wc_measured"][:], h5["timestamps"][:]
    for k, fr in enumerate(frames[0]):
        assert np.allclose(fr.T_wc, T_meas[k]) and fr.t == pytest.approx(ts[k])
        for d, r in zip(fr.detections, fr.rows, strict=True):
            assert d.n_px == side["columns"]["n_px"][r]


def test_cli_measure_and_bad_input(tiny, tmp_path, capsys):
    assert synth_main(["measure", str(tiny), "--out", str(tmp_path / "m"), "--seed", "1", "--quiet"]) == 0
    assert (tmp_path / "m" / "cosypose_Tiny-test.sidecar.json").is_file()
    bad = tmp_path / "bad.yaml"
    bad.write_text("method: cosy\nnoise:\n  xy: {a: 0.01, bogus: 1}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*noise\.xy\.bogus"):
        load_profile(bad)
    assert synth_main(["measure", str(tiny), "--profile", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "noise.xy.bogus" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="unknown profile"):
        load_profile("nosuchprofile")
    nogt = tmp_path / "NoGT"
    shutil.copytree(tiny, nogt)
    (nogt / "test" / "000000" / "scene_gt.json").unlink()
    (nogt / "test" / "000000" / "scene_gt_info.json").unlink()
    assert synth_main(["measure", str(nogt), "--out", str(tmp_path / "y"), "--quiet"]) == 2
    assert "without GT" in capsys.readouterr().err
