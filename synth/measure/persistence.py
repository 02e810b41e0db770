"""How a per-frame pose estimator's errors persist: over frames and over the object's VIEW, for any BOP results
CSV against a dataset's ground truth (``synth measure-report``; definitions in docs/measurements.md).

Per GT instance (object track: the gt index of ``scene_gt.json`` with its obj_id) and frame, the estimate of that
label nearest in translation to the GT is matched to it (greedy one-to-one when a label has several instances;
with ``scene_gt_info.json``, instances with no visible pixel are not matched). Its error is taken against a
reference pose: the track's robust median WORLD pose (``median``: static objects; the true camera of
``scene_camera.json`` maps camera to world) or the GT pose (``gt``: what moving objects need); ``auto`` takes the
median for tracks whose GT world pose does not move and the GT for the others. Errors in the CAMERA frame:

- ``x``, ``y``, ``z``: ``t_est - t_ref`` (mm; z = depth along the optical axis);
- ``rot``: the angle of ``R_ref^T R_est`` (deg);
- ``rotvec``: the rotation vector of ``R_est R_ref^T`` (the error rotation in the camera frame), its three
  components pooled (deg).

Gross errors (translation > 100 mm or rotation > 30 deg) count towards the gross fraction and are left out of
everything else. Each track's errors are standardised per axis (its mean subtracted, divided by its std); the
correlation of two frames' errors is the mean of the products of standardised errors over pairs of frames of
the same track, pooled over tracks and scenes, binned by the VIEW change between the two frames (angle between
the GT viewing directions object -> camera in the object frame) or by their lag in frames. 90 % intervals come
from a bootstrap over tracks. No MuJoCo: numpy and scipy (imported when used) only, vectorised over pairs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.layout import DatasetLayout, missing_files_error
from posebop.results import Estimate, parse_results_name, read_results, summarize_problems
from posebop.scene import read_scene_camera, read_scene_gt, read_scene_gt_info
from posecore.errors import UserError
from posecore.geometry import invert, so3_log

AXES = ("x", "y", "z", "rot", "rotvec")
REFERENCE_AXES = ("x", "y", "z", "rot")  # the axes the real CosyPose figures exist for
REFERENCE_CHOICES = ("auto", "median", "gt")
GROSS_MM = 100.0
GROSS_DEG = 30.0
LAGS = (1, 10, 30)
# Named view-change bins (deg, [lo, hi)): the real figure "< 1 deg" and the curve around 1, 5, 10, 20 deg.
VIEW_BINS: dict[str, tuple[float, float]] = {"<1": (0.0, 1.0), "1": (0.0, 2.0), "5": (4.0, 6.0),
                                             "10": (9.0, 11.0), "20": (18.0, 22.0)}
CURVE_STEP_DEG = 1.0  # the fine curve (1/e crossing, plots): [0, 1), [1, 2), ... up to CURVE_MAX_DEG
CURVE_MAX_DEG = 60.0
MIN_TRACK_SAMPLES = 5  # non-gross samples a track needs to be standardised
MIN_NEAR_FRACTION = 0.2  # below it, the CSV is taken for another dataset's
MAD_TO_STD = 1.4826
# A track whose GT world pose moves by more than this is "moving" for --reference auto (float noise is far below).
MOVING_MM = 1.0
MOVING_DEG = 0.5

# Real CosyPose, measured on its output for one 351-frame static sequence of the paper's kind (camera on a 0.5 m
# hemisphere, ~2.2 deg view change per frame, 8 objects; median reference, camera-frame errors, gross left out):
# the table of docs/reference-facts.md section 6. The one place these numbers live. One sequence: wide intervals
# (e.g. y at lag 10 is [-0.04, 0.24] at 90 %), targets within tolerances, not exact values.
REAL_COSYPOSE: dict = {
    "source": "real CosyPose, one 351-frame static HOPE-like sequence (docs/reference-facts.md section 6)",
    "corr_below_1deg": (0.84, 0.98),  # range over the axes
    "decay_length_deg": {"x": 16.0, "y": 7.0, "z": 7.0, "rot": 12.0},  # L of corr ~ exp(-view change / L)
    "one_over_e_deg": {"x": (15.0, 15.0), "y": (5.0, 10.0), "z": (5.0, 10.0), "rot": (5.0, 10.0)},
    "lag": {"x": {1: 0.91, 10: 0.32, 30: 0.0}, "y": {1: 0.80, 10: 0.00, 30: 0.0},
            "z": {1: 0.74, 10: 0.07, 30: 0.0}, "rot": {1: 0.66, 10: 0.12, 30: 0.0}},
    "scatter": {"x": 1.4, "y": 1.2, "z": 5.3, "rot": 2.7},  # mm, mm, mm, deg
    "gross_fraction": 0.10,
}


def reference_curve(view_deg: float, axis: str) -> float:
    """Real CosyPose's correlation at a view change (deg) as its fitted decay ``exp(-view / L)`` (reference facts)."""
    return math.exp(-view_deg / REAL_COSYPOSE["decay_length_deg"][axis])


@dataclass(frozen=True)
class TrackErrors:
    """Matched estimates of one object track, in frame order. ``frame``: index of the frame in the scene (0 =
    first image); ``t_err`` (m, 3) mm and ``rotvec`` (m, 3) rad in the camera frame; ``angle`` (m,) deg;
    ``view`` (m, 3): unit GT direction object -> camera in the object frame; ``gross`` (m,) bool."""

    scene_id: int
    gt_id: int
    obj_id: int
    reference: str
    n_frames: int
    frame: np.ndarray
    t_err: np.ndarray
    rotvec: np.ndarray
    angle: np.ndarray
    view: np.ndarray
    gross: np.ndarray


def rotation_median(R: np.ndarray, iterations: int = 30, tol_rad: float = 1e-7) -> np.ndarray:
    """Geometric (L1) median on SO(3) of rotations ``R`` (n, 3, 3): Weiszfeld steps in the tangent space from the
    medoid, so that up to half of the rotations can be flips without moving it."""
    from scipy.spatial.transform import Rotation

    rots = Rotation.from_matrix(R)
    sample = rots[np.linspace(0, len(rots) - 1, min(len(rots), 400)).astype(int)]
    q = sample.as_quat()
    dist = 2.0 * np.arccos(np.clip(np.abs(q @ q.T), 0.0, 1.0))
    current = sample[int(np.argmin(dist.sum(axis=1)))]
    for _ in range(iterations):
        v = (current.inv() * rots).as_rotvec()
        w = 1.0 / np.maximum(np.linalg.norm(v, axis=1), 1e-9)
        step = (w[:, None] * v).sum(axis=0) / w.sum()
        current = current * Rotation.from_rotvec(step)
        if np.linalg.norm(step) < tol_rad:
            break
    return current.as_matrix()


def _is_moving(T_wo: np.ndarray) -> bool:
    dt = np.linalg.norm(T_wo[:, :3, 3] - T_wo[0, :3, 3], axis=1).max() * 1000.0
    dR = np.einsum("ji,njk->nik", T_wo[0, :3, :3], T_wo[:, :3, :3])
    angle = np.degrees(np.linalg.norm(so3_log(dR), axis=1)).max()
    return bool(dt > MOVING_MM or angle > MOVING_DEG)


def track_errors(scene_id: int, gt_id: int, obj_id: int, n_frames: int, frame: np.ndarray, T_co_est: np.ndarray,
                 T_co_gt: np.ndarray, T_wc: np.ndarray, moving: bool, reference: str = "auto") -> TrackErrors:
    """Errors of one track's matched estimates ``T_co_est`` (m, 4, 4) against its reference (module docstring),
    with the GT poses ``T_co_gt`` and true cameras ``T_wc`` of the same frames; ``moving``: whether its GT world
    pose moves (decides ``auto``)."""
    use = ("gt" if moving else "median") if reference == "auto" else reference
    if use == "gt":
        T_ref = T_co_gt
    else:
        T_wo = T_wc @ T_co_est
        T_wo_ref = np.eye(4)
        T_wo_ref[:3, :3] = rotation_median(T_wo[:, :3, :3])
        T_wo_ref[:3, 3] = np.median(T_wo[:, :3, 3], axis=0)
        T_cw = np.array([invert(T) for T in T_wc])
        T_ref = T_cw @ T_wo_ref
    t_err = (T_co_est[:, :3, 3] - T_ref[:, :3, 3]) * 1000.0
    R_ref, R_est = T_ref[:, :3, :3], T_co_est[:, :3, :3]
    rotvec = so3_log(np.einsum("nij,nkj->nik", R_est, R_ref))  # R_est R_ref^T
    angle = np.degrees(np.linalg.norm(rotvec, axis=1))  # also the angle of R_ref^T R_est
    t_gt = T_co_gt[:, :3, 3]
    view = -np.einsum("nji,nj->ni", T_co_gt[:, :3, :3], t_gt)  # R^T (-t): the camera seen from the object
    view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-12)
    gross = (np.linalg.norm(t_err, axis=1) > GROSS_MM) | (angle > GROSS_DEG)
    return TrackErrors(scene_id, gt_id, obj_id, use, n_frames, np.asarray(frame, dtype=np.int64), t_err, rotvec,
                       angle, view, gross)


# --- reading a CSV against a dataset ------------------------------------------------------------------------

@dataclass
class MatchCounts:
    """Estimates read (``rows``), used (in the selected scenes), matched to a GT instance, near (matched within
    GROSS_MM of the GT: the check that the CSV belongs to the dataset), and the malformed rows skipped."""

    rows: int = 0
    used: int = 0
    matched: int = 0
    near: int = 0
    frames: int = 0
    malformed: list[tuple[int, str]] | None = None


def _greedy_match(gt_t: np.ndarray, est_t: np.ndarray) -> list[tuple[int, int]]:
    """(gt index, estimate index) pairs, nearest in translation first, each used once."""
    d = np.linalg.norm(gt_t[:, None, :] - est_t[None, :, :], axis=2)
    if d.shape == (1, 1):
        return [(0, 0)]
    pairs, used_g, used_e = [], set(), set()
    for flat in np.argsort(d, axis=None, kind="stable"):
        g, e = divmod(int(flat), d.shape[1])
        if g not in used_g and e not in used_e:
            pairs.append((g, e))
            used_g.add(g)
            used_e.add(e)
            if len(used_g) == d.shape[0] or len(used_e) == d.shape[1]:
                break
    return pairs


def _scene_tracks(layout: DatasetLayout, scene_id: int, gt: dict, estimates: dict[int, list[Estimate]],
                  reference: str, counts: MatchCounts) -> list[TrackErrors]:
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    info_path = layout.scene_file(scene_id, "scene_gt_info.json")
    info = read_scene_gt_info(info_path) if info_path.is_file() else None
    im_ids = sorted(gt)
    counts.frames += len(im_ids)
    T_wc = np.array([np.eye(4) if im not in cams or cams[im].T_cw is None else invert(cams[im].T_cw)
                     for im in im_ids])
    # per track (gt_id, obj_id): GT poses of every frame it is in (for 'moving') and the matched estimates
    gt_of: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = {}
    matched: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = {}
    for k, im in enumerate(im_ids):
        insts = gt[im]
        for g, inst in enumerate(insts):
            gt_of.setdefault((g, inst.obj_id), []).append((k, inst.T_co))
        ests = estimates.get(im, [])
        by_label: dict[int, list[Estimate]] = {}
        for e in ests:
            by_label.setdefault(e.obj_id, []).append(e)
        for obj, es in by_label.items():
            cand = [g for g, inst in enumerate(insts) if inst.obj_id == obj and
                    (info is None or g >= len(info[im]) or info[im][g].px_count_visib > 0)]
            if not cand:
                continue
            gt_t = np.array([insts[g].T_co[:3, 3] for g in cand])
            est_t = np.array([e.T_co[:3, 3] for e in es])
            for gi, ei in _greedy_match(gt_t, est_t):
                g = cand[gi]
                matched.setdefault((g, obj), []).append((k, es[ei].T_co))
                counts.matched += 1
                counts.near += int(np.linalg.norm(gt_t[gi] - est_t[ei]) * 1000.0 < GROSS_MM)
    tracks = []
    for (g, obj), items in sorted(matched.items()):
        gt_frames = dict(gt_of[(g, obj)])
        frame = np.array([k for k, _ in items])
        T_all = np.array([T for _, T in gt_of[(g, obj)]])
        T_wo_gt = T_wc[[k for k, _ in gt_of[(g, obj)]]] @ T_all
        tracks.append(track_errors(scene_id, g, obj, len(im_ids), frame, np.array([T for _, T in items]),
                                   np.array([gt_frames[k] for k in frame]), T_wc[frame], _is_moving(T_wo_gt),
                                   reference))
    return tracks


def _first_line(by_line: dict[int, str]) -> str:
    line = min(by_line)
    more = f" (and {len(by_line) - 1} more rows)" if len(by_line) > 1 else ""
    return f"line {line}: {by_line[line]}{more}"


def load_error_tracks(dataset: Path, csv: Path, split: str = "test", scenes: Sequence[int] | None = None,
                      reference: str = "auto") -> tuple[list[TrackErrors], MatchCounts, list[int]]:
    """Tracks with their errors, the match counts and the scene ids, for the estimates of ``csv`` in
    ``dataset``. UserError (one line, naming the file) for a dataset without GT, an unknown reference, a CSV
    that is not a results file, names scenes or images the dataset lacks, or whose estimates mostly lie nowhere
    near a GT instance of their label (another dataset's)."""
    if reference not in REFERENCE_CHOICES:
        raise UserError(f"--reference: '{reference}' is not one of {', '.join(REFERENCE_CHOICES)}")
    dataset, csv = Path(dataset), Path(csv)
    layout = DatasetLayout(dataset, split)
    scene_ids = layout.select_scenes(scenes)
    all_ids = set(layout.scene_ids())
    missing = layout.missing_files(scene_ids, ("scene_gt.json", "scene_camera.json"))
    if missing:
        raise missing_files_error(missing, "for the errors against ground truth")
    rows, read = read_results(csv, strict=False)
    counts = MatchCounts(rows=len(rows) + read.skipped, malformed=list(read.problems))
    per_scene: dict[int, dict[int, list[Estimate]]] = {}
    first_line: dict[tuple[int, int], int] = {}
    unknown: dict[int, str] = {}
    for e, line in zip(rows, read.kept_lines, strict=True):
        if e.scene_id not in all_ids:
            unknown[line] = f"scene_id {e.scene_id} is not a scene of {layout.split_dir}"
        elif e.scene_id in scene_ids:
            per_scene.setdefault(e.scene_id, {}).setdefault(e.im_id, []).append(e)
            first_line.setdefault((e.scene_id, e.im_id), line)
    gts = {sid: read_scene_gt(layout.scene_file(sid, "scene_gt.json")) for sid in scene_ids}
    for sid in scene_ids:
        for im in per_scene.get(sid, {}):
            if im not in gts[sid]:
                unknown[first_line[(sid, im)]] = f"im_id {im} is not an image of scene {sid}"
    if unknown:
        raise BopFormatError(f"{csv}: {_first_line(unknown)}: a results file of another dataset?")
    counts.used = sum(len(es) for ims in per_scene.values() for es in ims.values())
    if counts.used == 0:
        raise BopFormatError(f"{csv}: no usable estimate for scene(s) {', '.join(map(str, scene_ids))} "
                             f"({counts.rows} rows, {read.skipped} malformed)")
    tracks: list[TrackErrors] = []
    for sid in scene_ids:
        tracks += _scene_tracks(layout, sid, gts[sid], per_scene.get(sid, {}), reference, counts)
    if counts.near < MIN_NEAR_FRACTION * counts.used:
        try:
            named = f" (its name says dataset '{parse_results_name(csv)[1]}')"
        except BopFormatError:
            named = ""
        raise BopFormatError(f"{csv}: only {counts.near} of its {counts.used} estimates lie within {GROSS_MM:g} mm "
                             f"of a GT instance of their label in their image of {dataset}: a results file of "
                             f"another dataset?{named}")
    return tracks, counts, scene_ids


# --- the figures --------------------------------------------------------------------------------------------

def _standardised(track: TrackErrors) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(frame, view, Z) of the non-gross samples; Z (m, 7): x, y, z, rot, rotvec x/y/z, each standardised over
    the track (NaN for an axis that does not vary)."""
    keep = ~track.gross
    if keep.sum() < MIN_TRACK_SAMPLES:
        return None
    E = np.column_stack([track.t_err[keep], track.angle[keep], np.degrees(track.rotvec[keep])])
    std = E.std(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        Z = np.where(std > 1e-12, (E - E.mean(axis=0)) / std, np.nan)
    return track.frame[keep], track.view[keep], Z


def _pool_rotvec(S: np.ndarray) -> np.ndarray:
    """(..., 7) per-column sums -> (..., 5): x, y, z, rot, rotvec (its three columns summed)."""
    return np.concatenate([S[..., :4], S[..., 4:7].sum(axis=-1, keepdims=True)], axis=-1)


def _pair_sums(track: TrackErrors, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per track: sums and counts of products of standardised errors over pairs of frames, by view-change bin
    (fine curve and VIEW_BINS) and by lag (LAGS); shapes (bins, 5)."""
    nb, nl, nv = len(edges) - 1, len(LAGS), len(VIEW_BINS)
    zeros = (np.zeros((nb, 5)), np.zeros((nb, 5)), np.zeros((nv + nl, 5)), np.zeros((nv + nl, 5)))
    st = _standardised(track)
    if st is None:
        return zeros
    frame, view, Z = st
    valid = np.isfinite(Z)
    Z0 = np.where(valid, Z, 0.0)
    i, j = np.triu_indices(len(frame), 1)
    chord = np.linalg.norm(view[i] - view[j], axis=1)
    theta = np.degrees(2.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0)))
    prod = Z0[i] * Z0[j]
    both = (valid[i] & valid[j]).astype(np.float64)
    fine = np.digitize(theta, edges) - 1
    inside = (fine >= 0) & (fine < nb)
    S_f = np.stack([np.bincount(fine[inside], prod[inside, a], nb) for a in range(7)], axis=1)
    N_f = np.stack([np.bincount(fine[inside], both[inside, a], nb) for a in range(7)], axis=1)
    S_n, N_n = np.zeros((nv + nl, 7)), np.zeros((nv + nl, 7))
    for b, (lo, hi) in enumerate(VIEW_BINS.values()):
        m = (theta >= lo) & (theta < hi)
        S_n[b], N_n[b] = prod[m].sum(axis=0), both[m].sum(axis=0)
    lag = frame[j] - frame[i]
    for b, L in enumerate(LAGS):
        m = lag == L
        S_n[nv + b], N_n[nv + b] = prod[m].sum(axis=0), both[m].sum(axis=0)
    return _pool_rotvec(S_f), _pool_rotvec(N_f), _pool_rotvec(S_n), _pool_rotvec(N_n)


def _ratio(S: np.ndarray, N: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(N > 0, S / np.where(N > 0, N, 1.0), np.nan)


def one_over_e_crossing(centres: np.ndarray, curve: np.ndarray) -> float | None:
    """First view change (deg) at which ``curve`` (correlation at bin ``centres``) falls below 1/e, linear between
    centres; None when it starts below 1/e or never falls below it (empty bins are skipped)."""
    ok = np.isfinite(curve)
    c, y = centres[ok], curve[ok]
    if len(y) == 0 or y[0] < 1.0 / math.e:
        return None
    below = np.flatnonzero(y < 1.0 / math.e)
    if len(below) == 0:
        return None
    k = int(below[0])
    return float(c[k - 1] + (y[k - 1] - 1.0 / math.e) / (y[k - 1] - y[k]) * (c[k] - c[k - 1]))


def _robust_std(values: np.ndarray) -> float | None:
    if values.size == 0:
        return None
    return float(MAD_TO_STD * np.median(np.abs(values - np.median(values))))


def _interval(samples: np.ndarray) -> list[float | None]:
    """90 % percentile interval of bootstrap samples (NaN / None ignored); [None, None] when too few."""
    s = np.asarray([np.nan if v is None else v for v in samples], dtype=np.float64)
    s = s[np.isfinite(s)]
    if s.size < 10:
        return [None, None]
    return [float(np.percentile(s, 5)), float(np.percentile(s, 95))]


def _num(x) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def persistence_figures(tracks: Sequence[TrackErrors], bootstrap: int = 200, seed: int = 0) -> dict:
    """The pooled figures of ``tracks`` as JSON-ready data (keys in docs/measurements.md): correlation by view
    change (named bins and the fine curve), its 1/e crossing, autocorrelation by lag, non-gross scatter, gross
    fraction, sample counts, and 90 % intervals from ``bootstrap`` resamples of the tracks (0: none)."""
    edges = np.arange(0.0, CURVE_MAX_DEG + CURVE_STEP_DEG / 2, CURVE_STEP_DEG)
    centres = 0.5 * (edges[:-1] + edges[1:])
    sums = [_pair_sums(t, edges) for t in tracks]
    T = len(tracks)
    S_f = np.array([s[0] for s in sums]).reshape(T, len(centres), 5)
    N_f = np.array([s[1] for s in sums]).reshape(T, len(centres), 5)
    S_n = np.array([s[2] for s in sums]).reshape(T, len(VIEW_BINS) + len(LAGS), 5)
    N_n = np.array([s[3] for s in sums]).reshape(T, len(VIEW_BINS) + len(LAGS), 5)
    n_gross = np.array([t.gross.sum() for t in tracks], dtype=np.float64)
    n_matched = np.array([len(t.gross) for t in tracks], dtype=np.float64)

    def figures(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, list, float]:
        curve = _ratio(np.tensordot(w, S_f, 1), np.tensordot(w, N_f, 1))
        named = _ratio(np.tensordot(w, S_n, 1), np.tensordot(w, N_n, 1))
        cross = [one_over_e_crossing(centres, curve[:, a]) for a in range(5)]
        gross = float(w @ n_gross / (w @ n_matched)) if w @ n_matched > 0 else float("nan")
        return curve, named, cross, gross

    curve, named, cross, gross = figures(np.ones(T))
    nv = len(VIEW_BINS)
    counts_named = N_n.sum(axis=0)
    out: dict = {
        "correlation_by_view": {b: {a: _num(named[k, ai]) for ai, a in enumerate(AXES)}
                                for k, b in enumerate(VIEW_BINS)},
        "one_over_e_deg": {a: cross[ai] for ai, a in enumerate(AXES)},
        "autocorrelation": {str(L): {a: _num(named[nv + k, ai]) for ai, a in enumerate(AXES)}
                            for k, L in enumerate(LAGS)},
        "scatter": _scatter(tracks),
        "gross_fraction": _num(gross),
        "pairs_by_view": {b: int(counts_named[k, 0]) for k, b in enumerate(VIEW_BINS)},
        "pairs_by_lag": {str(L): int(counts_named[nv + k, 0]) for k, L in enumerate(LAGS)},
        "curve": {"view_deg": centres.tolist(), "pairs": N_f.sum(axis=0)[:, 0].astype(int).tolist(),
                  **{a: [_num(v) for v in curve[:, ai]] for ai, a in enumerate(AXES)}},
    }
    if bootstrap > 0 and T > 1:
        rng = np.random.default_rng(seed)
        draws = [figures(rng.multinomial(T, np.full(T, 1.0 / T)).astype(np.float64)) for _ in range(bootstrap)]
        named_b = np.array([d[1] for d in draws])
        out["interval90"] = {
            "bootstrap": bootstrap,
            "correlation_by_view": {b: {a: _interval(named_b[:, k, ai]) for ai, a in enumerate(AXES)}
                                    for k, b in enumerate(VIEW_BINS)},
            "one_over_e_deg": {a: _interval(np.array([d[2][ai] for d in draws], dtype=object))
                               for ai, a in enumerate(AXES)},
            "autocorrelation": {str(L): {a: _interval(named_b[:, nv + k, ai]) for ai, a in enumerate(AXES)}
                                for k, L in enumerate(LAGS)},
            "gross_fraction": _interval(np.array([d[3] for d in draws])),
        }
    return out


def _scatter(tracks: Sequence[TrackErrors]) -> dict[str, float | None]:
    """Robust std (1.4826 MAD) of the non-gross errors about each track's median, pooled: x, y, z (mm), rot (the
    angle, deg) and rotvec (camera-frame rotation vector components pooled, deg)."""
    parts: dict[str, list[np.ndarray]] = {a: [] for a in AXES}
    for t in tracks:
        keep = ~t.gross
        if not keep.any():
            continue
        for ai, a in enumerate(("x", "y", "z")):
            parts[a].append(t.t_err[keep, ai] - np.median(t.t_err[keep, ai]))
        parts["rot"].append(t.angle[keep] - np.median(t.angle[keep]))
        rv = np.degrees(t.rotvec[keep])
        parts["rotvec"].append((rv - np.median(rv, axis=0)).ravel())
    return {a: _robust_std(np.concatenate(v)) if v else None for a, v in parts.items()}


def persistence_report(dataset: Path, csv: Path, split: str = "test", scenes: Sequence[int] | None = None,
                       reference: str = "auto", bootstrap: int = 200, seed: int = 0) -> dict:
    """Everything ``synth measure-report`` prints, as JSON-ready data: inputs, counts, the figures
    (:func:`persistence_figures`) and the real CosyPose figures (REAL_COSYPOSE) beside them."""
    tracks, counts, scene_ids = load_error_tracks(dataset, csv, split, scenes, reference)
    figures = persistence_figures(tracks, bootstrap=bootstrap, seed=seed)
    used = [t for t in tracks if (~t.gross).sum() >= MIN_TRACK_SAMPLES]
    real = {k: v for k, v in REAL_COSYPOSE.items()}
    real["correlation_by_view_model"] = {b: {a: round(reference_curve(0.5 * (lo + hi) if b != "<1" else 0.5, a), 3)
                                             for a in REFERENCE_AXES} for b, (lo, hi) in VIEW_BINS.items()}
    return {
        "dataset": str(dataset), "csv": str(csv), "split": split, "scenes": scene_ids, "reference": reference,
        "units": {"x": "mm", "y": "mm", "z": "mm", "rot": "deg", "rotvec": "deg", "view": "deg"},
        "gross_threshold": {"mm": GROSS_MM, "deg": GROSS_DEG},
        "frames": counts.frames,
        "estimates": {"rows": counts.rows, "used": counts.used, "matched": counts.matched,
                      "not_matched": counts.used - counts.matched, "malformed": len(counts.malformed or [])},
        "tracks": {"matched": len(tracks), "standardised": len(used),
                   "median_reference": sum(t.reference == "median" for t in tracks),
                   "gt_reference": sum(t.reference == "gt" for t in tracks)},
        "samples": {"matched": int(sum(len(t.gross) for t in tracks)),
                    "gross": int(sum(int(t.gross.sum()) for t in tracks))},
        "figures": figures,
        "real_cosypose": real,
        "malformed_rows": summarize_problems(counts.malformed or []),
    }


# --- text ----------------------------------------------------------------------------------------------------

def _cell(value: float | None, interval: Sequence[float | None] | None = None, digits: int = 2) -> str:
    if value is None:
        return "-"
    text = f"{value:.{digits}f}"
    if interval and interval[0] is not None:
        text += f" [{interval[0]:.{digits}f},{interval[1]:.{digits}f}]"
    return text


def _real_range(lo: float, hi: float, digits: int = 0) -> str:
    return f"~{lo:.{digits}f}" if lo == hi else f"{lo:.{digits}f}-{hi:.{digits}f}"


def format_persistence(report: dict) -> str:
    """The readable table of :func:`persistence_report`: one row per figure (axes x, y, z, rot, rotvec) and,
    under it, real CosyPose's figure where one exists."""
    fig, real = report["figures"], report["real_cosypose"]
    ci = fig.get("interval90", {})
    est, trk, smp = report["estimates"], report["tracks"], report["samples"]
    width, label_w = 20, 28
    lines = [
        f"{Path(report['csv']).name} against {report['dataset']} ({report['split']}): {len(report['scenes'])} "
        f"scene(s), {report['frames']} frames, {trk['matched']} object tracks with estimates",
        f"estimates: {est['used']} used, {est['matched']} matched to a GT instance of their label (nearest in "
        f"translation), {est['not_matched']} not matched" + (f"; {est['malformed']} malformed rows skipped"
                                                               if est["malformed"] else ""),
        f"reference ({report['reference']}): robust median world pose for {trk['median_reference']} tracks, GT "
        f"pose for {trk['gt_reference']}; {trk['standardised']} tracks with >= {MIN_TRACK_SAMPLES} non-gross samples",
        "errors in the camera frame: x, y, z (depth) mm; rot = angle of R_ref^T R_est, deg; rotvec = rotation "
        "vector of R_est R_ref^T, components pooled, deg",
        f"gross (> {GROSS_MM:g} mm or > {GROSS_DEG:g} deg) left out of all but the gross fraction; correlation = "
        "mean product of per-track standardised errors over pairs of frames",
    ]
    if ci:
        lines.append(f"[a,b]: 90 % interval, bootstrap over object tracks ({ci['bootstrap']} resamples); "
                     "'real': real CosyPose (one sequence, wide intervals)")
    lines += ["", f"{'figure':<{label_w}}" + "".join(f"{a:>{width}}" for a in AXES)]

    def row(label: str, values: dict, intervals: dict | None = None, digits: int = 2) -> None:
        cells = [_cell(values.get(a), (intervals or {}).get(a), digits) for a in AXES]
        lines.append(f"{label:<{label_w}}" + "".join(f"{c:>{width}}" for c in cells))

    def real_row(cells: dict[str, str]) -> None:
        lines.append(f"{'  real':<{label_w}}" + "".join(f"{cells.get(a, ''):>{width}}" for a in AXES))

    lo, hi = real["corr_below_1deg"]
    for b, (blo, bhi) in VIEW_BINS.items():
        label = "corr, view change < 1 deg" if b == "<1" else f"corr, view {b} deg [{blo:g},{bhi:g})"
        row(f"{label}", fig["correlation_by_view"][b], ci.get("correlation_by_view", {}).get(b))
        model = real["correlation_by_view_model"][b]
        real_row({a: f"{lo:.2f}-{hi:.2f}" for a in REFERENCE_AXES} if b == "<1" else
                 {a: f"~{model[a]:.2f}" for a in REFERENCE_AXES})
    row("view change at 1/e (deg)", fig["one_over_e_deg"], ci.get("one_over_e_deg"), digits=1)
    real_row({a: _real_range(*real["one_over_e_deg"][a]) for a in REFERENCE_AXES})
    for L in LAGS:
        row(f"autocorrelation, lag {L}", fig["autocorrelation"][str(L)], ci.get("autocorrelation", {}).get(str(L)))
        real_row({a: ("~0" if L == 30 else f"{real['lag'][a][L]:.2f}") for a in REFERENCE_AXES})
    row("non-gross scatter (mm, deg)", fig["scatter"], digits=1)
    real_row({a: f"{real['scatter'][a]:.1f}" for a in REFERENCE_AXES})
    gross = _cell(fig["gross_fraction"], ci.get("gross_fraction"), 3)
    lines.append(f"{'gross fraction':<{label_w}}{gross:>{width}}   ({smp['gross']} of {smp['matched']} matched; "
                 f"real ~{real['gross_fraction']:.2f})")
    pairs = ", ".join(f"{b}: {n}" for b, n in fig["pairs_by_view"].items())
    lags = ", ".join(f"{L}: {n}" for L, n in fig["pairs_by_lag"].items())
    lines += ["", f"pairs per view bin (deg) {pairs}; per lag (frames) {lags}",
              "real 'corr, view' rows ~: real CosyPose's fit exp(-view change / L), L = "
              + " / ".join(f"{real['decay_length_deg'][a]:g}" for a in REFERENCE_AXES) + " deg (x / y / z / rot)"]
    if report["malformed_rows"]:
        lines.append("malformed rows skipped: " + "; ".join(report["malformed_rows"]))
    return "\n".join(lines)


def write_persistence_json(path: Path, report: dict) -> None:
    """Write :func:`persistence_report`'s result atomically (posebop.jsonio: temporary file, then rename)."""
    from posebop.jsonio import write_json

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, report)
