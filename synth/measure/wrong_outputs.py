"""Where a per-frame pose estimator's wrong outputs fall: their rate by visible pixel count, by visible fraction and
by kind, and how long they last (``synth wrong-report``; definitions in docs/measurements.md).

An estimate is **wrong** when it is more than 50 mm or 30 deg from the pose it should have. Two references:

- ``gt`` (a dataset with ``scene_gt.json``): right when some GT instance of its label in that image is within
  50 mm and 30 deg. Otherwise its kind is ``flip`` (an instance of the label within 50 mm, rotation off),
  ``not_in_scene`` (the label has no instance anywhere in the scene: a hallucination), ``wrong_label`` (it sits
  within 50 mm of an instance of another label) or ``gross_pose`` (the rest: depth errors, far-off poses).
- ``median`` (no ground truth, e.g. a real estimator's stream): per scene and label the estimates' WORLD poses
  (through the sidecar's camera poses) are clustered (densest first, 50 mm radius); a cluster holding estimates
  in at least ``min_support`` of the scene's frames is an instance, with its robust median pose as reference.
  Kinds as above, with the instances in place of the GT; a label without an instance is ``not_in_scene``.

Pixel counts are the estimate's own (the sidecar's ``n_px``), so the figures need nothing but what a tracker is
given. Quintiles are of the estimates' pixel counts. Persistence: per object track (scene, label, instance), over
pairs of consecutive images that both have an estimate on the track, P(wrong at k+1 | wrong at k), and the
lengths of runs of wrong estimates. No MuJoCo: numpy and scipy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from posebop.formats.sidecar import read_sidecar, sidecar_path
from posebop.layout import DatasetLayout, missing_files_error
from posebop.results import Estimate, read_results
from posebop.scene import read_scene_gt, read_scene_gt_info
from posecore.errors import UserError

WRONG_MM = 50.0
WRONG_DEG = 30.0
KINDS = ("ok", "flip", "gross_pose", "wrong_label", "not_in_scene")
OK, FLIP, GROSS_POSE, WRONG_LABEL, NOT_IN_SCENE = range(5)
PX_EDGES = (0.0, 1000.0, 2000.0, 3000.0, 4000.0, 6000.0, 10000.0, 20000.0, math.inf)
VISIB_EDGES = (0.0, 0.3, 0.5, 0.7, 0.9, 1.0 + 1e-9)
RUN_BINS = ((1, 1), (2, 3), (4, 10), (11, None))
REFERENCES = ("auto", "gt", "median")
MIN_SUPPORT = 0.1

# Real CosyPose on the authors' static HOPE stream (robotic_experiment/ros_cosy_tracking/data of the authors'
# repository; 351 frames, 8 instances), median reference: what `synth wrong-report` gives on it after
# `python -m research.real_streams` has converted it. The one place these numbers live.
REAL_COSYPOSE_WRONG: dict = {
    "source": "real CosyPose, the authors' static HOPE stream (351 frames, median reference)",
    "estimates": 2566,
    "quintile_rates": [0.48, 0.05, 0.05, 0.04, 0.02],
    "drop_smallest_quintile_removes": 0.75,
    "not_in_scene_rate": 0.013,
    "p_wrong_given_wrong": 0.70,
}


@dataclass(frozen=True)
class LabelledEstimates:
    """Per estimate: ``scene_id``, ``im_id``, ``obj_id``, ``n_px`` (its visible pixel count), ``visib`` (the visible
    fraction of the instance it refers to; NaN where unknown), ``kind`` (index into ``KINDS``) and ``track`` (an id
    of the object track it belongs to: same scene, label and instance)."""

    scene_id: np.ndarray
    im_id: np.ndarray
    obj_id: np.ndarray
    n_px: np.ndarray
    visib: np.ndarray
    kind: np.ndarray
    track: np.ndarray

    @property
    def wrong(self) -> np.ndarray:
        return self.kind != OK


def _rotation_deg(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angles (deg) of ``R_a^T R_b`` for stacks (n, 3, 3) against one (3, 3) or (n, 3, 3)."""
    c = (np.einsum("...ji,...ji->...", R_a, R_b) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def classify(t_est: np.ndarray, R_est: np.ndarray, same_t: np.ndarray, same_R: np.ndarray,
             other_t: np.ndarray, label_present: bool) -> tuple[int, int]:
    """Kind of one estimate (``t_est`` m, ``R_est``) against the reference instances of its label (``same_t``
    (k, 3), ``same_R`` (k, 3, 3)) and of the other labels (``other_t`` (j, 3)); ``label_present``: the label has an
    instance in the scene. Returns (kind, index of the nearest same-label instance or -1)."""
    if len(same_t):
        d = np.linalg.norm(same_t - t_est, axis=1) * 1000.0
        a = _rotation_deg(same_R, R_est)
        near = d <= WRONG_MM
        right = near & (a <= WRONG_DEG)
        if right.any():
            return OK, int(np.argmin(np.where(right, d, np.inf)))
        nearest = int(np.argmin(d))
        if near.any():
            return FLIP, nearest
    else:
        nearest = -1
    if not label_present:
        return NOT_IN_SCENE, -1
    if len(other_t) and float(np.min(np.linalg.norm(other_t - t_est, axis=1))) * 1000.0 <= WRONG_MM:
        return WRONG_LABEL, nearest
    return GROSS_POSE, nearest


def _by_image(estimates: Sequence[Estimate]) -> dict[int, dict[int, list[int]]]:
    out: dict[int, dict[int, list[int]]] = {}
    for k, e in enumerate(estimates):
        out.setdefault(e.scene_id, {}).setdefault(e.im_id, []).append(k)
    return out


def label_against_gt(dataset: Path, estimates: Sequence[Estimate], split: str = "test") -> LabelledEstimates:
    """Kinds against the ground truth of ``dataset`` (module docstring); estimates of scenes or images the dataset
    lacks are a UserError."""
    layout = DatasetLayout(dataset, split)
    n = len(estimates)
    kind = np.zeros(n, np.int64)
    track = np.full(n, -1, np.int64)
    visib = np.full(n, np.nan)
    track_ids: dict[tuple, int] = {}
    for sid, images in _by_image(estimates).items():
        scene = layout.scene(sid)
        if not scene.scene_gt.is_file():
            raise UserError(missing_files_error(scene.scene_gt, what=f"scene {sid}"))
        gt = read_scene_gt(scene.scene_gt)
        info = read_scene_gt_info(scene.scene_gt_info) if scene.scene_gt_info.is_file() else {}
        present = {g.obj_id for rows in gt.values() for g in rows}
        for im_id, idx in images.items():
            if im_id not in gt:
                raise UserError(f"{dataset}: scene {sid} has no image {im_id} (is the CSV for this dataset?)")
            rows = gt[im_id]
            T = np.array([g.T_co for g in rows]).reshape(-1, 4, 4)
            labels = np.array([g.obj_id for g in rows], np.int64)
            vis = np.array([i.visib_fract for i in info.get(im_id, [])] or [np.nan] * len(rows))
            for k in idx:
                e = estimates[k]
                same = np.flatnonzero(labels == e.obj_id)
                kd, j = classify(e.T_co[:3, 3], e.T_co[:3, :3], T[same, :3, 3], T[same, :3, :3],
                                 T[labels != e.obj_id, :3, 3], e.obj_id in present)
                gt_id = int(same[j]) if j >= 0 else -1
                kind[k] = kd
                if gt_id >= 0 and gt_id < len(vis):
                    visib[k] = vis[gt_id]
                track[k] = track_ids.setdefault((sid, e.obj_id, gt_id), len(track_ids))
    return _labelled(estimates, kind, visib, track)


def _labelled(estimates: Sequence[Estimate], kind, visib, track) -> LabelledEstimates:
    """Labelled estimates without pixel counts (NaN: the caller adds the sidecar's)."""
    return LabelledEstimates(
        scene_id=np.array([e.scene_id for e in estimates], np.int64),
        im_id=np.array([e.im_id for e in estimates], np.int64),
        obj_id=np.array([e.obj_id for e in estimates], np.int64),
        n_px=np.full(len(estimates), np.nan), visib=visib, kind=kind, track=track)


def instance_clusters(t_w: np.ndarray, im_ids: np.ndarray, n_frames: int,
                      min_support: float = MIN_SUPPORT) -> list[np.ndarray]:
    """The instances of one label among its estimates' world positions ``t_w`` (n, 3, m): densest-first clusters
    of ``WRONG_MM`` radius, each kept when its estimates come from at least ``min_support`` of the ``n_frames``
    frames (``im_ids``: each estimate's frame); the member indices of each kept cluster, densest first."""
    remaining = np.arange(len(t_w))
    out = []
    while len(remaining):
        sub = t_w[remaining]
        close = np.linalg.norm(sub[:, None] - sub[None], axis=2) * 1000.0 <= WRONG_MM
        members = remaining[close[int(np.argmax(close.sum(axis=1)))]]
        remaining = np.setdiff1d(remaining, members)
        if len(np.unique(im_ids[members])) >= min_support * n_frames:
            out.append(members)
    return out


def _instances(t_w: np.ndarray, R_w: np.ndarray, im_ids: np.ndarray, n_frames: int,
               min_support: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Instances of one label in one scene (:func:`instance_clusters`), each with its median translation and
    robust median rotation."""
    from synth.measure.persistence import rotation_median

    return [(np.median(t_w[m], axis=0), rotation_median(R_w[m]))
            for m in instance_clusters(t_w, im_ids, n_frames, min_support)]


def label_against_median(estimates: Sequence[Estimate], T_wc: dict[tuple[int, int], np.ndarray],
                         min_support: float = MIN_SUPPORT) -> LabelledEstimates:
    """Kinds against each scene's instances found from the estimates themselves (module docstring); ``T_wc``:
    camera pose in the world per (scene_id, im_id), m. Images without a camera pose are a UserError."""
    n = len(estimates)
    kind = np.zeros(n, np.int64)
    track = np.full(n, -1, np.int64)
    track_ids: dict[tuple, int] = {}
    for sid, images in _by_image(estimates).items():
        idx = np.array([k for ks in images.values() for k in ks])
        missing = [im for im in images if (sid, im) not in T_wc]
        if missing:
            raise UserError(f"scene {sid}: no camera pose for image {missing[0]} (the median reference needs the "
                            "camera poses of the sidecar's frames)")
        T_w = np.array([T_wc[(sid, estimates[k].im_id)] @ estimates[k].T_co for k in idx])
        labels = np.array([estimates[k].obj_id for k in idx])
        ims = np.array([estimates[k].im_id for k in idx])
        # per label: its instances' reference translations and rotations, and the other labels' translations
        refs: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for lab in np.unique(labels):
            m = labels == lab
            found = _instances(T_w[m, :3, 3], T_w[m, :3, :3], ims[m], len(images), min_support)
            refs[int(lab)] = (np.array([t for t, _ in found]).reshape(-1, 3),
                              np.array([R for _, R in found]).reshape(-1, 3, 3))
        others = {lab: np.concatenate([t for o, (t, _) in refs.items() if o != lab] or [np.zeros((0, 3))])
                  for lab in refs}
        for row, k in enumerate(idx):
            lab = int(labels[row])
            same_t, same_R = refs[lab]
            kd, j = classify(T_w[row, :3, 3], T_w[row, :3, :3], same_t, same_R, others[lab], len(same_t) > 0)
            kind[k] = kd
            track[k] = track_ids.setdefault((sid, lab, j), len(track_ids))
    return _labelled(estimates, kind, np.full(n, np.nan), track)


def _rate(wrong: np.ndarray, mask: np.ndarray) -> float | None:
    return float(wrong[mask].mean()) if mask.any() else None


def persistence(lab: LabelledEstimates) -> dict:
    """P(wrong at k+1 | wrong at k) over consecutive images of each track (an image counts as wrong on a track
    when none of its estimates on it is right), and the shares of wrong estimates by run length."""
    pairs = both = 0
    runs: list[int] = []
    order = np.lexsort((lab.im_id, lab.track, lab.scene_id))
    per_image: dict[tuple[int, int], dict[int, bool]] = {}
    for k in order:
        key = (int(lab.scene_id[k]), int(lab.track[k]))
        im = int(lab.im_id[k])
        d = per_image.setdefault(key, {})
        d[im] = d.get(im, True) and bool(lab.wrong[k])
    for frames in per_image.values():
        ims = sorted(frames)
        run = 0
        for a, b in zip(ims, ims[1:] + [None], strict=True):
            if frames[a]:
                run += 1
            if b is not None and b == a + 1 and frames[a]:
                pairs += 1
                both += frames[b]
            if run and (b is None or b != a + 1 or not frames[b]):
                runs.append(run)
                run = 0
    runs_arr = np.array(runs, np.int64)
    total = max(int(runs_arr.sum()), 1)
    shares = {}
    for lo, hi in RUN_BINS:
        m = (runs_arr >= lo) & (runs_arr <= (hi if hi is not None else np.iinfo(np.int64).max))
        shares[f"{lo}" if hi == lo else f"{lo}-{hi}" if hi else f">{lo - 1}"] = float(runs_arr[m].sum() / total)
    return {"p_wrong_given_wrong": both / pairs if pairs else None, "pairs": pairs,
            "run_shares": shares, "longest_run": int(runs_arr.max()) if len(runs_arr) else 0}


def wrong_figures(lab: LabelledEstimates) -> dict:
    """The report's figures (module docstring) from labelled estimates that have pixel counts."""
    wrong = lab.wrong
    n = len(wrong)
    px = lab.n_px
    fig: dict = {"estimates": n, "wrong_rate": float(wrong.mean()) if n else None,
                 "kinds": {name: float(np.mean(lab.kind == i)) if n else None for i, name in enumerate(KINDS)}}
    if n >= 5 and np.isfinite(px).all():
        edges = np.quantile(px, [0.2, 0.4, 0.6, 0.8])
        q = np.searchsorted(edges, px, side="right")
        rates = [_rate(wrong, q == i) for i in range(5)]
        others = [r for r in rates[1:] if r is not None]
        fig["quintile_edges_px"] = edges.tolist()
        fig["quintile_rates"] = rates
        fig["quintile_kinds"] = [{name: float(np.mean(lab.kind[q == i] == j)) if (q == i).any() else None
                                  for j, name in enumerate(KINDS) if j != OK} for i in range(5)]
        fig["smallest_over_others"] = (rates[0] / np.mean(others) if rates[0] is not None and others
                                       and np.mean(others) > 0 else None)
        fig["drop_smallest_quintile_removes"] = float(wrong[q == 0].sum() / wrong.sum()) if wrong.any() else None
        fig["px_bins"] = [{"lo": lo, "hi": hi, "n": int(m.sum()), "wrong_rate": _rate(wrong, m)}
                          for lo, hi in zip(PX_EDGES[:-1], PX_EDGES[1:], strict=False)
                          for m in [(px >= lo) & (px < hi)]]
    vis = lab.visib
    if np.isfinite(vis).any():
        fig["visib_bins"] = [{"lo": lo, "hi": min(hi, 1.0), "n": int(m.sum()), "wrong_rate": _rate(wrong, m)}
                             for lo, hi in zip(VISIB_EDGES[:-1], VISIB_EDGES[1:], strict=False)
                             for m in [np.isfinite(vis) & (vis >= lo) & (vis < hi)]]
    fig["persistence"] = persistence(lab)
    return fig


def _camera_poses(sidecar) -> dict[tuple[int, int], np.ndarray]:
    return {(int(sid), int(im)): T for sid, fr in sidecar.frames.items()
            for im, T in zip(fr.im_id, fr.T_wc, strict=True)}


def wrong_report(csv: Path, dataset: Path | None = None, reference: str = "auto", split: str = "test",
                 scenes: Sequence[int] | None = None, min_support: float = MIN_SUPPORT) -> dict:
    """Everything ``synth wrong-report`` prints, as a dict: the estimator's figures beside real CosyPose's. The
    CSV needs its sidecar (pixel counts; camera poses for the median reference)."""
    if reference not in REFERENCES:
        raise UserError(f"--reference: {reference!r} is not one of {', '.join(REFERENCES)}")
    if reference == "auto":
        reference = "gt" if dataset is not None else "median"
    if reference == "gt" and dataset is None:
        raise UserError("--reference gt needs --dataset (a dataset with scene_gt.json)")
    estimates, read = read_results(csv, strict=False)
    side_path = sidecar_path(csv)
    if not side_path.is_file():
        raise UserError(f"{side_path}: missing (the report needs the estimates' pixel counts)")
    with open(csv) as fh:
        n_rows = sum(1 for _ in fh) - 1
    sidecar = read_sidecar(side_path, n_rows=n_rows)
    if read.skipped:
        print(f"{csv}: skipped {read.skipped} of {n_rows} rows ({read.problems[0][1]}, ...)")
    n_px = sidecar.n_px[np.asarray(read.kept_lines, np.int64) - 2]  # line 2 is data row 0
    if scenes is not None:
        keep = [k for k, e in enumerate(estimates) if e.scene_id in set(scenes)]
        estimates = [estimates[k] for k in keep]
        n_px = n_px[keep]
    if not estimates:
        raise UserError(f"{csv}: no estimates{' in the chosen scenes' if scenes is not None else ''}")
    if reference == "gt":
        lab = label_against_gt(Path(dataset), estimates, split)
    else:
        lab = label_against_median(estimates, _camera_poses(sidecar), min_support)
    lab = replace(lab, n_px=n_px)
    return {"csv": str(csv), "dataset": None if dataset is None else str(dataset), "reference": reference,
            "thresholds": {"mm": WRONG_MM, "deg": WRONG_DEG}, "figures": wrong_figures(lab),
            "real": REAL_COSYPOSE_WRONG}


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def format_wrong_report(report: dict) -> str:
    """The report as text: the estimator's row and real CosyPose's, side by side."""
    f, real = report["figures"], report["real"]
    lines = [f"{report['csv']}: {f['estimates']} estimates, reference {report['reference']}, wrong = more than "
             f"{WRONG_MM:.0f} mm or {WRONG_DEG:.0f} deg off"]
    lines.append(f"wrong rate {_pct(f['wrong_rate'])}; by kind: " + ", ".join(
        f"{k} {_pct(v)}" for k, v in f["kinds"].items() if k != "ok"))
    if "quintile_rates" in f:
        edges = ", ".join(f"{e:.0f}" for e in f["quintile_edges_px"])
        lines.append(f"wrong rate by visible-pixel quintile (edges {edges} px), smallest first:")
        lines.append("  this estimator  " + "  ".join(_pct(r) for r in f["quintile_rates"])
                     + f"   smallest / others {_pct(f['smallest_over_others'])}x, dropping the smallest 20 % removes "
                     f"{_pct(f['drop_smallest_quintile_removes'])} of the wrong")
        lines.append("  real CosyPose   " + "  ".join(_pct(r) for r in real["quintile_rates"])
                     + f"   dropping the smallest 20 % removes {_pct(real['drop_smallest_quintile_removes'])}")
        lines.append("by visible pixels: " + ", ".join(
            f"[{b['lo']:.0f}, {b['hi']:.0f}) {_pct(b['wrong_rate'])} (n {b['n']})" for b in f["px_bins"] if b["n"]))
    if "visib_bins" in f:
        lines.append("by visible fraction: " + ", ".join(
            f"[{b['lo']:.1f}, {b['hi']:.1f}) {_pct(b['wrong_rate'])} (n {b['n']})" for b in f["visib_bins"] if b["n"]))
    p = f["persistence"]
    lines.append(f"label not in the scene {_pct(f['kinds']['not_in_scene'])} of estimates (real "
                 f"{_pct(real['not_in_scene_rate'])}); P(wrong at k+1 | wrong at k) {_pct(p['p_wrong_given_wrong'])} "
                 f"(real {_pct(real['p_wrong_given_wrong'])}); wrong estimates in runs of " + ", ".join(
                     f"{k}: {_pct(v)}" for k, v in p["run_shares"].items()) + f"; longest {p['longest_run']}")
    return "\n".join(lines)

