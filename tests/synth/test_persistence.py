"""``synth measure-report``: the persistence figures of estimates whose errors come from a known process.

The datasets are BOP GT files written here (no rendering: the report reads scene_gt.json and scene_camera.json
only): a camera circling the objects four times in 600 frames (~2 deg of view change per frame, so a view comes
back every ~150 frames), four static objects (two of the same label) and, in one case, a moving one. Estimates
are the GT with errors drawn from (a) an AR(1) process over frames, (b) a Gaussian process over the object's
viewing direction with a known correlation exp(-(chord / L)^2), plus gross errors and false positives. (No large
matrix algebra here: multi-threaded BLAS crawls on a loaded machine.)"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from posebop.results import Estimate, write_results
from posebop.scene import CameraFrame, CameraIntrinsics, GtPose, write_camera_json, write_scene_camera, write_scene_gt
from posecore.geometry import invert
from synth.cli import main as synth_main
from synth.measure.persistence import LAGS, VIEW_BINS, one_over_e_crossing, persistence_report, rotation_median

N_FRAMES = 600
N_SCENES = 4
LABELS = (1, 2, 3, 3)  # two instances of label 3: the nearest-in-translation matching must keep them apart
SIGMA_MM = np.array([2.0, 2.0, 6.0])
SIGMA_ROT_DEG = 1.5
GROSS_FRACTION = 0.1
K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


@dataclass
class Scene:
    T_wc: np.ndarray  # (n, 4, 4)
    T_wo: np.ndarray  # (n, m, 4, 4)
    labels: tuple[int, ...]


def _look_at(centre: np.ndarray) -> np.ndarray:
    """T_wc of an OpenCV camera at ``centre`` looking at the world origin, world z up."""
    z = -centre / np.linalg.norm(centre)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = centre
    return T


def _scene(rng: np.random.Generator, moving: bool = False, labels: tuple[int, ...] = LABELS) -> Scene:
    k = np.arange(N_FRAMES)
    azimuth = 2 * np.pi * k / 150 + rng.uniform(0, 2 * np.pi)
    elevation = np.radians(40 + 20 * np.sin(2 * np.pi * k / 450))
    centres = 0.5 * np.column_stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                     np.sin(elevation)])
    T_wc = np.array([_look_at(c) for c in centres])
    labels = labels + ((4,) if moving else ())
    T_wo = np.tile(np.eye(4), (N_FRAMES, len(labels), 1, 1))
    for i in range(len(labels)):
        T_wo[:, i, :3, :3] = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)).as_matrix()
        T_wo[:, i, :3, 3] = [0.08 * (i - 1.5), rng.uniform(-0.05, 0.05), 0.03]
    if moving:  # slides 0.6 m and turns 180 deg over the sequence
        T_wo[:, -1, 0, 3] += np.linspace(-0.3, 0.3, N_FRAMES)
        T_wo[:, -1, :3, :3] = Rotation.from_euler("z", np.linspace(0, np.pi, N_FRAMES)[:, None]).as_matrix()
    return Scene(T_wc, T_wo, labels)


def _T_co(sc: Scene) -> np.ndarray:
    T_cw = np.array([invert(T) for T in sc.T_wc])
    return np.einsum("nij,nmjk->nmik", T_cw, sc.T_wo)


def _write_dataset(root: Path, scenes: list[Scene]) -> Path:
    root.mkdir(parents=True)
    write_camera_json(root / "camera.json", CameraIntrinsics(640, 480, 600.0, 600.0, 320.0, 240.0, 1.0))
    for sid, sc in enumerate(scenes):
        d = root / "test" / f"{sid:06d}"
        d.mkdir(parents=True)
        T_co = _T_co(sc)
        write_scene_gt(d / "scene_gt.json", {k: [GtPose(o, T_co[k, i]) for i, o in enumerate(sc.labels)]
                                             for k in range(N_FRAMES)})
        write_scene_camera(d / "scene_camera.json", {k: CameraFrame(K, 1.0, invert(sc.T_wc[k]))
                                                     for k in range(N_FRAMES)})
    return root


def _ar1(rng: np.random.Generator, n: int, rho: float, dims: int) -> np.ndarray:
    z = np.empty((n, dims))
    z[0] = rng.standard_normal(dims)
    for k in range(1, n):
        z[k] = rho * z[k - 1] + np.sqrt(1 - rho**2) * rng.standard_normal(dims)
    return z


def _view_angles(views: np.ndarray) -> np.ndarray:
    """Angles (deg) between unit view directions (n, 3), pairwise (n, n); from the chord: accurate when small."""
    chord = np.linalg.norm(views[:, None] - views[None], axis=2)
    return np.degrees(2 * np.arcsin(np.clip(chord / 2, 0.0, 1.0)))


def _views(T_co: np.ndarray) -> np.ndarray:
    """Unit direction object -> camera in the object frame (n, 3) of poses T_co (n, 4, 4)."""
    v = -np.einsum("nji,nj->ni", T_co[:, :3, :3], T_co[:, :3, 3])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def view_kernel(theta_deg: np.ndarray, length_deg: float) -> np.ndarray:
    """Correlation of the 'view' process between two views theta_deg apart: exp(-(chord / L)^2), chord = 2 sin(
    theta / 2) on the unit sphere; 1/e at theta ~ L."""
    chord = 2 * np.sin(np.radians(theta_deg) / 2)
    return np.exp(-(chord / np.radians(length_deg)) ** 2)


def _view_process(rng: np.random.Generator, views: np.ndarray, length_deg: float, dims: int,
                  features: int = 400) -> np.ndarray:
    """Samples (n, dims) of a unit-variance process over the view direction with correlation ``view_kernel``:
    random Fourier features of the Gaussian kernel exp(-|d1 - d2|^2 / (2 l^2)), l = L / sqrt(2), in R^3."""
    scale = np.sqrt(2) / np.radians(length_deg)
    out = np.empty((len(views), dims))
    for c in range(dims):
        omega = rng.normal(0.0, scale, (features, 3))
        phase = sum(views[:, i:i + 1] * omega[:, i] for i in range(3)) + rng.uniform(0, 2 * np.pi, features)
        out[:, c] = np.sqrt(2.0 / features) * np.cos(phase).sum(axis=1)
    return out


VIEW_LENGTHS_DEG = {"x": 11.0, "y": 7.0, "z": 4.0, "rotvec": 9.0}


@dataclass
class Drawn:
    """The standardised errors drawn for one track (n, 6: x, y, z, rotation vector) and its gross frames."""

    z: np.ndarray
    gross: np.ndarray
    views: np.ndarray


def _estimates(scenes: list[Scene], errors: str, rng: np.random.Generator) -> tuple[list[Estimate], list[Drawn]]:
    """Estimates of every instance in every frame: GT with camera-frame errors from the ``errors`` process
    ('ar1': coefficient 0.9 per frame; 'view': ``view_kernel`` with L per axis x, y, z, rotation vector),
    10 % flips (gross), and one false positive of an absent label per frame; and what was drawn, per track."""
    rows, drawn = [], []
    for sid, sc in enumerate(scenes):
        T_co = _T_co(sc)
        for i in range(len(sc.labels)):
            if errors == "ar1":
                z = _ar1(rng, N_FRAMES, 0.9, 6)
            else:
                z = np.column_stack([_view_process(rng, _views(T_co[:, i]), L, 3 if axis == "rotvec" else 1)
                                     for axis, L in VIEW_LENGTHS_DEG.items()])
            flip = rng.random(N_FRAMES) < GROSS_FRACTION
            drawn.append(Drawn(z, flip, _views(T_co[:, i])))
            for k in range(N_FRAMES):
                T = T_co[k, i].copy()
                T[:3, 3] += z[k, :3] * SIGMA_MM / 1000.0
                T[:3, :3] = Rotation.from_rotvec(np.radians(SIGMA_ROT_DEG) * z[k, 3:]).as_matrix() @ T[:3, :3]
                if flip[k]:
                    T[:3, :3] = T[:3, :3] @ Rotation.from_euler("x", 180, degrees=True).as_matrix()
                rows.append(Estimate(sid, k, sc.labels[i], 0.9, T))
        for k in range(N_FRAMES):
            T = np.eye(4)
            T[:3, 3] = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.5]
            rows.append(Estimate(sid, k, 9, 0.3, T))
    rows.sort(key=lambda e: (e.scene_id, e.im_id))
    return rows, drawn


def _direct(drawn: list[Drawn], bins: dict[str, tuple[float, float]], lags: tuple[int, ...]) -> dict:
    """The report's correlations written out from their definition on the drawn errors (gross frames left out,
    each track and axis standardised): mean product over pairs of frames by view-change bin and by lag, per
    axis x, y, z and rotvec (its three components pooled)."""
    S, N = {}, {}
    for d in drawn:
        keep = np.flatnonzero(~d.gross)
        z = (d.z[keep] - d.z[keep].mean(axis=0)) / d.z[keep].std(axis=0)
        i, j = np.triu_indices(len(keep), 1)
        theta = _view_angles(d.views[keep])[i, j]
        prod = z[i] * z[j]
        groups = {b: (theta >= lo) & (theta < hi) for b, (lo, hi) in bins.items()}
        groups.update({f"lag{L}": keep[j] - keep[i] == L for L in lags})
        for name, m in groups.items():
            S[name] = S.get(name, 0.0) + prod[m].sum(axis=0)
            N[name] = N.get(name, 0) + int(m.sum())
    return {name: dict(zip(("x", "y", "z", "rotvec"), [*(S[name][:3] / N[name]), S[name][3:].mean() / N[name]],
                           strict=True)) for name in S}


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict:
    rng = np.random.default_rng(7)
    root = tmp_path_factory.mktemp("persist")
    scenes = [_scene(rng, moving=(sid == 0)) for sid in range(N_SCENES)]
    ds = _write_dataset(root / "Circle", scenes)
    out = {"dataset": ds, "scenes": scenes}
    for kind in ("ar1", "view"):
        out[kind] = root / kind / f"{kind}_Circle-test.csv"
        out[kind].parent.mkdir()
        rows, out[f"{kind}_drawn"] = _estimates(scenes, kind, np.random.default_rng(11))
        write_results(out[kind], rows)
    # another dataset's estimates: same scene and image ids, other objects, cameras and places
    out["other_csv"] = root / "other" / "ar1_Other-test.csv"
    out["other_csv"].parent.mkdir()
    other = [_scene(np.random.default_rng(99), moving=(sid == 0), labels=(5, 6, 7, 7)) for sid in range(N_SCENES)]
    write_results(out["other_csv"], _estimates(other, "ar1", np.random.default_rng(3))[0])
    return out


def test_frame_persistent_errors(data):
    rep = persistence_report(data["dataset"], data["ar1"], bootstrap=50)
    exact = persistence_report(data["dataset"], data["ar1"], reference="gt", bootstrap=0)["figures"]
    fig = rep["figures"]
    n_tracks = N_SCENES * len(LABELS) + 1
    assert rep["tracks"]["matched"] == n_tracks and rep["tracks"]["gt_reference"] == 1  # auto: GT for the mover
    assert rep["estimates"]["not_matched"] == N_SCENES * N_FRAMES  # the absent label's estimates
    assert fig["gross_fraction"] == pytest.approx(GROSS_FRACTION, abs=0.015)
    direct = _direct(data["ar1_drawn"], {"<1": VIEW_BINS["<1"]}, LAGS)
    for axis in ("x", "y", "z", "rotvec"):
        for L in LAGS:
            # against the GT the errors are exactly the drawn ones; about each track's median pose nearly so
            assert exact["autocorrelation"][str(L)][axis] == pytest.approx(direct[f"lag{L}"][axis], abs=1e-9)
            assert fig["autocorrelation"][str(L)][axis] == pytest.approx(direct[f"lag{L}"][axis], abs=0.04)
        assert exact["correlation_by_view"]["<1"][axis] == pytest.approx(direct["<1"][axis], abs=1e-9)
        # the process: AR(1) at 0.9 gives 0.9, 0.35, 0.04 (minus ~0.03: each track's own mean is subtracted)
        lag = exact["autocorrelation"]
        assert lag["1"][axis] == pytest.approx(0.9, abs=0.04)
        assert lag["10"][axis] == pytest.approx(0.9**10, abs=0.08)
        assert lag["30"][axis] == pytest.approx(0.0, abs=0.08)
        # views within 1 deg come back ~150 frames later, when the frame process has forgotten: ~0, within the
        # sampling error of ~0.1 of a bin made of a few revisits per track (the median reference's own small
        # error follows the view and adds a little)
        assert abs(exact["correlation_by_view"]["<1"][axis]) < 0.25
        assert abs(fig["correlation_by_view"]["<1"][axis]) < 0.3
    lag = fig["autocorrelation"]
    assert lag["1"]["rot"] < lag["1"]["x"] - 0.05  # the angle is a norm: its correlation is about rho^2
    assert fig["one_over_e_deg"]["x"] is None  # never above 1/e at any view change
    lo, hi = fig["interval90"]["autocorrelation"]["1"]["x"]
    assert lo < lag["1"]["x"] < hi and hi - lo < 0.1
    # scatter about the median: the drawn sigmas (mm), and the rotation-vector components (deg)
    for axis, sigma in zip("xyz", SIGMA_MM, strict=True):
        assert fig["scatter"][axis] == pytest.approx(sigma, rel=0.1)
    assert fig["scatter"]["rotvec"] == pytest.approx(SIGMA_ROT_DEG, rel=0.1)


def _expected_view_correlation(drawn: list[Drawn], length_deg: float, bins: dict[str, tuple[float, float]],
                                fine_edges: np.ndarray) -> tuple[dict[str, float], np.ndarray, float]:
    """What the report should find for the 'view' process: ``view_kernel`` between the frames of each track with
    the track's mean removed (the kernel centred over its frames, rescaled to unit variance), averaged over the
    pairs of frames in each of ``bins``, in each fine bin [fine_edges[k], fine_edges[k + 1]), and at lag 1."""
    S, N = dict.fromkeys(bins, 0.0), dict.fromkeys(bins, 0)
    S_fine, N_fine = np.zeros(len(fine_edges) - 1), np.zeros(len(fine_edges) - 1)
    S_lag, N_lag = 0.0, 0
    for d in drawn:
        theta = _view_angles(d.views)
        C = view_kernel(theta, length_deg)
        C = C - C.mean(axis=0) - C.mean(axis=1)[:, None] + C.mean()
        C /= np.mean(np.diag(C))
        i, j = np.triu_indices(len(C), 1)
        t, c = theta[i, j], C[i, j]
        for name, (lo, hi) in bins.items():
            m = (t >= lo) & (t < hi)
            S[name] += c[m].sum()
            N[name] += int(m.sum())
        k = np.digitize(t, fine_edges) - 1
        inside = (k >= 0) & (k < len(S_fine))
        S_fine += np.bincount(k[inside], c[inside], len(S_fine))
        N_fine += np.bincount(k[inside], minlength=len(S_fine))
        S_lag += np.diag(C, 1).sum()
        N_lag += len(C) - 1
    return {name: S[name] / N[name] for name in bins}, S_fine / N_fine, S_lag / N_lag


def test_view_persistent_errors(data):
    fig = persistence_report(data["dataset"], data["view"], bootstrap=0)["figures"]
    exact = persistence_report(data["dataset"], data["view"], reference="gt", bootstrap=0)["figures"]
    corr, centres = fig["correlation_by_view"], np.array(fig["curve"]["view_deg"])
    direct = _direct(data["view_drawn"], VIEW_BINS, (1,))
    for axis, L in VIEW_LENGTHS_DEG.items():
        expected, expected_curve, expected_lag1 = _expected_view_correlation(
            data["view_drawn"], L, VIEW_BINS, np.append(centres - 0.5, centres[-1] + 0.5))
        for b, value in expected.items():
            # against the GT the errors are exactly the drawn ones
            assert exact["correlation_by_view"][b][axis] == pytest.approx(direct[b][axis], abs=1e-9), (axis, b)
            # about each track's median pose (a few tenths of a mm off the GT) nearly so
            assert corr[b][axis] == pytest.approx(direct[b][axis], abs=0.06), (axis, b)
            # the process: one draw per track, so a sampling error of ~0.04 per bin
            assert exact["correlation_by_view"][b][axis] == pytest.approx(value, abs=0.12), (axis, b)
        assert corr["<1"][axis] > 0.8
        assert exact["one_over_e_deg"][axis] == pytest.approx(one_over_e_crossing(centres, expected_curve),
                                                              rel=0.25), axis
        # ~2 deg of view change per frame: lag 1 follows the view, not a frame process
        assert exact["autocorrelation"]["1"][axis] == pytest.approx(direct["lag1"][axis], abs=1e-9)
        assert exact["autocorrelation"]["1"][axis] == pytest.approx(expected_lag1, abs=0.1)
    assert fig["one_over_e_deg"]["z"] < fig["one_over_e_deg"]["y"] < fig["one_over_e_deg"]["x"]
    assert fig["gross_fraction"] == pytest.approx(GROSS_FRACTION, abs=0.015)


def test_reference_choice(data):
    median = persistence_report(data["dataset"], data["ar1"], scenes=[0], reference="median", bootstrap=0)
    gt = persistence_report(data["dataset"], data["ar1"], scenes=[0], reference="gt", bootstrap=0)
    # the mover against its median world pose is gross but in the middle third of its path (0.6 m, 180 deg);
    # against the GT it is like the others
    assert median["samples"]["gross"] > gt["samples"]["gross"] + 0.5 * N_FRAMES
    assert gt["figures"]["gross_fraction"] == pytest.approx(GROSS_FRACTION, abs=0.03)
    # for static objects the median of 600 estimates with 10 % flips is the GT pose within a few sigmas / sqrt(n)
    rng = np.random.default_rng(0)
    R = Rotation.from_rotvec(rng.normal(0, 0.02, (600, 3))).as_matrix()
    R[:60] = R[:60] @ Rotation.from_euler("x", 180, degrees=True).as_matrix()
    assert np.degrees(Rotation.from_matrix(rotation_median(R)).magnitude()) < 0.3


def test_cli_writes_json_and_refuses_another_datasets_csv(data, tmp_path, capsys):
    out = tmp_path / "report.json"
    assert synth_main(["measure-report", str(data["dataset"]), str(data["ar1"]), "--scenes", "1", "2",
                       "--bootstrap", "20", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "autocorrelation, lag 10" in printed and "real" in printed
    saved = json.loads(out.read_text())
    assert saved["scenes"] == [1, 2] and saved["figures"]["interval90"]["bootstrap"] == 20
    assert saved["real_cosypose"]["lag"]["x"]["1"] == 0.91
    lib = persistence_report(data["dataset"], data["ar1"], scenes=[1, 2], bootstrap=0)
    assert saved["figures"]["autocorrelation"] == lib["figures"]["autocorrelation"]

    bad_out = tmp_path / "bad.json"
    assert synth_main(["measure-report", str(data["dataset"]), str(data["other_csv"]), "--out", str(bad_out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another dataset" in err and "ar1_Other-test.csv" in err
    assert not bad_out.exists()
