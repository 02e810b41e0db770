"""``synth measure``'s view-dependent error process (``temporal.process: view``), the misspecified profile's error
model, determinism across workers, and the frame process's output kept byte for byte."""

import hashlib
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from posebop.models import ModelInfo
from posecore.errors import ConfigError
from posecore.geometry import ray_frame
from synth.measure import load_profile, measure_dataset
from synth.measure.profile import ViewField
from synth.measure.simulator import OK, FrameInput, SceneSimulator, sigma, student_t_scores
from synth.measure.viewfield import RandomViewField, view_kernel
from tests.synth.conftest import tiny_config

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
NO_GROSS = ["gross.flip.fraction=0", "gross.depth.fraction=0", "gross.confusion.fraction=0",
            "false_positives.wrong_label.fraction=0", "false_positives.spurious_rate=0", "detection.p_max=1.0",
            "detection.correlation=0", "detection.visib_mid=0.0", "detection.visib_width=0.01",
            "detection.truncation_penalty=0", "detection.px_mid=1.0", "size.enabled=false"]
# the view process with fixed lengths, so that the tests do not follow the bundled profile's calibration
VIEW = ["temporal.process=view", "temporal.view.x={view_deg: 16, roll_deg: 32, iid: 0.01, nu: 1.5}",
        "temporal.view.y={view_deg: 7, roll_deg: 14, iid: 0.01, nu: 1.5}",
        "temporal.view.z={view_deg: 7, roll_deg: 14, iid: 0.01, nu: 1.5}",
        "temporal.view.rot={view_deg: 12, roll_deg: 24, iid: 0.01, nu: 1.5}",
        "temporal.view.gross={view_deg: 20, roll_deg: 40, iid: 0.0, nu: 1.5}"]


def _frame(im_id, T_co, px=8000.0, visib=1.0, obj_ids=None, trunc=0.0, blurred=False):
    n = len(T_co)
    return FrameInput(im_id, np.array(T_co), np.array(obj_ids or [1] * n), np.full(n, visib, float),
                      np.full(n, float(px)), np.full(n, trunc), np.tile([10, 10, 50, 50], (n, 1)), np.zeros(n),
                      blurred, K, 640, 480)


def _sim(profile, seed=0, labels=(1, 2, 3)):
    infos = {i: ModelInfo(i, 0.1, np.full(3, -0.03), np.full(3, 0.06)) for i in labels}
    return SceneSimulator(profile, infos, np.random.default_rng(seed))


def _turned(deg: float, x: float = 0.0, axis=(0.0, 1.0, 0.0)) -> np.ndarray:
    """An object 0.5 m in front of the camera, turned by ``deg`` about ``axis`` (its view changes by ``deg``)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians(deg) * np.asarray(axis)).as_matrix()
    T[:3, 3] = [x, 0.02, 0.5]
    return T


def _own(dets):
    """The estimate of GT instance 0 (its own label), or None."""
    return next((d for d in dets if d.gt_id == 0 and d.obj_id == 1), None)


def _standardised_errors(dets, T_true) -> np.ndarray:
    """[t in C' (m); rotation vector (rad)] of instance 0's estimate (NO_GROSS detects it always)."""
    d = _own(dets)
    t = ray_frame(T_true[:3, 3]).T @ (d.T_co[:3, 3] - T_true[:3, 3])
    r = Rotation.from_matrix(T_true[:3, :3].T @ d.T_co[:3, :3]).as_rotvec()
    return np.r_[t, r]


def test_view_field_correlation_is_the_kernel():
    # over many draws, the field's correlation at a view change is the Matern kernel at view_deg / roll_deg
    f = ViewField(view_deg=16.0, roll_deg=32.0, iid=0.0, nu=1.5)
    R0s = Rotation.random(2000, random_state=1).as_matrix()
    for deg, axis, length in ((8.0, [1, 0, 0], 16.0), (16.0, [0, 1, 0], 16.0), (16.0, [0, 0, 1], 32.0)):
        Q = Rotation.from_rotvec(np.radians(deg) * np.array(axis, float)).as_matrix()
        prods = []
        for k, R0 in enumerate(R0s):
            fld = RandomViewField([f], [1], 128, np.random.default_rng(k))
            prods.append(fld(R0)[0] * fld(Q @ R0)[0])
        assert np.mean(prods) == pytest.approx(float(view_kernel(deg / length, 1.5)), abs=0.06)
    values = np.array([RandomViewField([f], [1], 128, np.random.default_rng(k))(R0s[0])[0] for k in range(2000)])
    assert values.mean() == pytest.approx(0.0, abs=0.1) and values.std() == pytest.approx(1.0, abs=0.1)
    assert view_kernel(1.0, 0.5) == pytest.approx(math.exp(-1.0)) and view_kernel(1.0, 2.5) == pytest.approx(
        math.exp(-1.0))


def test_same_view_seen_twice_gives_the_same_error_and_turning_decorrelates():
    # the object turns 60 deg away and back: frame k and frame 120 - k show the same view
    p = load_profile("cosypose", [*NO_GROSS, *VIEW])
    sim = _sim(p)
    views = [2.0 * k for k in range(61)] + [2.0 * (120 - k) for k in range(61, 121)]
    errs = [_standardised_errors(sim.frame(_frame(k, [_turned(v)])), _turned(v)) for k, v in enumerate(views)]
    E = np.array(errs)
    there, back = E[:60], E[120:60:-1]  # frames k and 120 - k
    s_z = sigma(p.noise.z, 8000)
    # same view: only the small independent part differs (iid 0.01 of the variance here)
    assert np.abs(there[:, 2] - back[:, 2]).max() < 0.6 * s_z
    assert np.corrcoef(there[:, 2], back[:, 2])[0, 1] > 0.9
    assert np.corrcoef(there[:, 3:].ravel(), back[:, 3:].ravel())[0, 1] > 0.9
    # the frame process gives unrelated errors on the way back
    q = load_profile("cosypose-ar1", NO_GROSS)
    sim = _sim(q)
    F = np.array([_standardised_errors(sim.frame(_frame(k, [_turned(v)])), _turned(v)) for k, v in enumerate(views)])
    assert abs(np.corrcoef(F[:60, 2], F[120:60:-1, 2])[0, 1]) < 0.5

    # over many instances: correlation with the first view falls with the view change, per axis length
    def errors_at(deg_list, seeds):
        out = []
        for s in seeds:
            sim = _sim(p, seed=s)
            out.append([_standardised_errors(sim.frame(_frame(k, [_turned(v)])), _turned(v))
                        for k, v in enumerate(deg_list)])
        return np.array(out)  # (seeds, views, 6)

    E = errors_at([0.0, 1.0, 5.0, 30.0, 0.0], range(300))
    z = E[:, :, 2] / s_z

    def corr(a, b):
        return float(np.mean(z[:, a] * z[:, b]) / np.sqrt(np.mean(z[:, a] ** 2) * np.mean(z[:, b] ** 2)))

    assert corr(0, 4) > 0.9 and corr(0, 1) > 0.9  # back to the same view / 1 deg away
    assert corr(0, 3) < 0.3 < corr(0, 2)  # 30 deg away (z: view_deg far below 30) vs 5 deg
    assert np.std(z) == pytest.approx(1.0, abs=0.15)  # the marginal sigma is the profile's


def test_gross_state_follows_view_regions():
    # a still object keeps its gross state; a turning object switches with its view, returning to the same state
    p = load_profile("cosypose", [*NO_GROSS, *VIEW, "gross.flip.fraction=0.3"])
    still, turned_back = [], []
    for s in range(200):
        sim = _sim(p, seed=s)
        kinds = [_own(sim.frame(_frame(k, [_turned(0.0)]))).error for k in range(20)]
        still.append(len(set(kinds)) == 1)
        sim = _sim(p, seed=s)
        views = [0.0, 90.0, 180.0, 90.0, 0.0]
        kinds = [_own(sim.frame(_frame(k, [_turned(v)]))).error for k, v in enumerate(views)]
        turned_back.append((kinds[0] == kinds[4], kinds[1] == kinds[3], kinds))
    assert all(still)
    assert all(a and b for a, b, _ in turned_back)
    first = np.array([k[0] != OK for _, _, k in turned_back])
    assert first.mean() == pytest.approx(0.3, abs=0.08)  # the profile's fraction
    switched = np.mean([k[0] != k[2] for _, _, k in turned_back])
    assert switched > 0.2  # 180 deg away: a different region for many instances


def test_image_raises_error_and_misspecified_profile():
    base = load_profile("cosypose", NO_GROSS)
    clear = load_profile("cosypose", [*NO_GROSS, "noise.occlusion_scale=2.0", "noise.truncation_scale=1.0"])

    def depth_spread(profile, visib, trunc, n=300):
        out = []
        for s in range(n):
            sim = _sim(profile, seed=s)
            out.append(_own(sim.frame(_frame(0, [_turned(0.0)], visib=visib, trunc=trunc))).T_co[2, 3] - 0.5)
        return np.std(out)

    assert depth_spread(clear, 0.5, 0.5) == pytest.approx(depth_spread(base, 0.5, 0.5) * 2.0 * 1.5, rel=0.01)
    assert depth_spread(clear, 1.0, 0.0) == pytest.approx(depth_spread(base, 1.0, 0.0), rel=1e-9)

    mis = load_profile("cosypose-misspecified")
    assert mis.noise.frame == "camera" and mis.noise.tail_dof > 2
    assert mis.noise.xy.form == mis.noise.z.form == mis.noise.rot.form == "power"
    # sigma follows a power law in n_px, not a*exp(-b n): the log-log slope is constant, the log-lin one is not
    n = np.array([1000.0, 4000.0, 16000.0, 64000.0])
    s = np.array([sigma(mis.noise.z, v) for v in n])
    slopes = np.diff(np.log(s)) / np.diff(np.log(1.0 + n / mis.noise.z.px_ref))
    assert np.allclose(slopes, -mis.noise.z.power)
    assert abs(np.diff(np.log(s))[0] / 3000 - np.diff(np.log(s))[2] / 48000) > 1e-5
    # camera-frame, heavy-tailed errors: an object far off the axis errs along the optical axis, not the ray
    clean_mis = load_profile("cosypose-misspecified", NO_GROSS)
    T = _turned(0.0, x=0.35)
    errs = []
    for seed in range(2000):
        sim = _sim(clean_mis, seed=seed)
        errs.append(_own(sim.frame(_frame(0, [T]))).T_co[:3, 3] - T[:3, 3])
    errs = np.array(errs)
    cam, ray = errs[:, 2], errs @ ray_frame(T[:3, 3])[:, 2]
    assert np.std(errs[:, 0]) < 0.3 * np.std(cam)  # camera x gets the small xy sigma: no leak of the depth error
    assert np.std(ray) < np.std(cam)
    kurtosis = np.mean((cam - cam.mean()) ** 4) / np.var(cam) ** 2
    assert kurtosis > 4.0  # Gaussian: 3


def test_student_t_scores_keep_unit_variance_with_heavy_tails():
    z = np.random.default_rng(0).standard_normal(200000)
    t = student_t_scores(z, 4.0)
    assert np.var(t) == pytest.approx(1.0, abs=0.05)
    assert np.mean(np.abs(t) > 4.0) > 5 * np.mean(np.abs(z) > 4.0)
    assert np.all(np.sign(t) == np.sign(z)) and np.all(np.diff(t[np.argsort(z)]) >= 0)  # monotone
    assert np.isfinite(student_t_scores(np.array([-40.0, 40.0]), 4.0)).all()


def test_new_profile_keys_validated(tmp_path):
    for key, value, match in (("noise.tail_dof", "1.5", "tail_dof"), ("noise.frame", "world", "noise.frame"),
                              ("noise.xy.form", "cubic", "noise.xy.form"),
                              ("temporal.process", "clock", "temporal.process"),
                              ("temporal.view.y", "{view_deg: 10, roll_deg: 5}", "roll_deg"),
                              ("temporal.view.x.nu", "0.1", "temporal.view.x.nu"),
                              ("gross.depth_min", "-0.1", "gross.depth_min")):
        with pytest.raises(ConfigError, match=match):
            load_profile("cosypose", [f"{key}={value}"])


def _golden_frames(n=240):
    out = []
    for k in range(n):
        T = []
        for i, (x, y) in enumerate(((0.0, 0.05), (0.12, -0.06), (-0.1, 0.02))):
            M = np.eye(4)
            M[:3, :3] = Rotation.from_rotvec([0.01 * k * (i + 1), 0.02 * k, 0.5]).as_matrix()
            M[:3, 3] = [x + 0.001 * k, y, 0.5 + 0.2 * np.sin(0.02 * k + i)]
            T.append(M)
        visib = np.array([0.9, 0.5 + 0.4 * np.sin(0.05 * k), 0.3])
        px = np.array([9000.0, 3000.0 + 20 * k, 800.0]) * (k % 37 != 0)
        out.append(FrameInput(k, np.array(T), np.array([1, 2, 2]), visib, px, np.array([0.0, 0.1, 0.3]),
                              np.tile([10, 10, 50, 50], (3, 1)), np.full(3, 5.0 * (k % 5 == 0)), k % 5 == 0, K,
                              640, 480))
    return out


@pytest.mark.parametrize("overrides, expected", [
    ([], "f89f4e97f1de341de14f6b91092b2119534d98483623948ea325dd8cd9ce27f2"),
    (["temporal.view_deg=5"], "42fae6bace38674454c812aa3fc8709543b6d7471ab3d500fee79dc8b4122d18"),
])
def test_frame_process_output_unchanged(overrides, expected):
    # digests of the estimates the simulator gave before the view process existed (the old bundled profile,
    # now cosypose-ar1, on a fixed sequence with blur, occlusion, a missing object and two instances of a label)
    sim = _sim(load_profile("cosypose-ar1", overrides), seed=7)
    h = hashlib.sha256()
    for fr in _golden_frames():
        for d in sim.frame(fr):
            h.update(repr((d.obj_id, d.gt_id, d.error, round(d.score, 6), np.round(d.T_co, 9).tolist())).encode())
    assert h.hexdigest() == expected


@pytest.fixture(scope="module")
def two_scenes(tmp_path_factory):
    from synth.generate import generate_dataset

    out = tmp_path_factory.mktemp("two") / "Tiny"
    generate_dataset(tiny_config("scenes=2"), out, workers=1, progress=False)
    return out


def test_measure_deterministic_across_workers(two_scenes, tmp_path):
    one = measure_dataset(two_scenes, load_profile(), tmp_path / "one", seed=4, progress=False, workers=1)
    two = measure_dataset(two_scenes, load_profile(), tmp_path / "two", seed=4, progress=False, workers=2)
    assert one.rows > 0 and one.scenes == 2
    assert one.csv.read_bytes() == two.csv.read_bytes()
    assert one.sidecar.read_bytes() == two.sidecar.read_bytes()
    # a scene's measurements do not depend on the other scenes
    alone = measure_dataset(two_scenes, load_profile(), tmp_path / "alone", seed=4, scene_ids=[1], progress=False)
    rows_1 = [line for line in one.csv.read_text().splitlines()[1:] if line.startswith("1,")]
    assert alone.csv.read_text().splitlines()[1:] == rows_1
