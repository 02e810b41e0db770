"""Recall-precision fronts of output-threshold sweeps, for comparing trackers on the same estimates: the sweep
grid, the stored project tracker runs with each track's measurement count (so that an output rule with a
confirmation count can be re-applied too), the figures read off a front, and the recall-precision figure.

The grid is finer than the tuning harness's (13 x 13 thresholds over the same decades): precision-oriented points
lie between the coarse grid's steps.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.formats.tracks import iter_scenes
from posebop.results import Estimate
from posecore.geometry import invert
from research.operating_point import OperatingPoint, pareto_front
from research.sweep import recall_precision
from tracker.config import OutputConfig
from tracker.output import confidence_scores, ellipsoid_volumes, output_flags

TAU_T_FRONT = tuple(float(f"{x:.3g}") for x in np.logspace(-10.5, -3.5, 13))  # m^3
TAU_R_FRONT = tuple(float(f"{x:.3g}") for x in np.logspace(-8.0, -1.0, 13))  # rad^3
GRID = tuple((tt, tr) for tt in TAU_T_FRONT for tr in TAU_R_FRONT)


# the support rules an ablation can re-apply: at least k measurements within the last w seconds, k one of these
SUPPORT_K = (1, 3, 5, 10)


@dataclass
class ProjectOutputs:
    """The project tracker's per-frame track states of a run (its ``.h5``), with each track's measurement count
    so far: ``frames[(scene_id, im_id)]`` = (T_co (n,4,4), obj_ids (n,), world positions (n,3), vol_t (n,),
    vol_r (n,), n_meas (n,), support ages (n, len(SUPPORT_K)): seconds since the track's k-th newest measurement,
    inf with fewer), tracks in id order (as ``Tracker.predict``); ``viewpoints[(scene_id, im_id)]``: the world
    position of that frame's camera."""

    frames: dict[tuple[int, int], tuple] = field(default_factory=dict)
    viewpoints: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)

    @classmethod
    def from_h5(cls, path: Path, scene_ids: Sequence[int] | None = None) -> ProjectOutputs:
        frames: dict[tuple[int, int], tuple] = {}
        views: dict[tuple[int, int], np.ndarray] = {}
        for scene in iter_scenes(Path(path), scene_ids):
            T_cw = {int(i): invert(T) for i, T in zip(scene.camera_im_id, scene.camera_T_wc, strict=True)}
            views.update({(scene.scene_id, int(i)): T[:3, 3]
                          for i, T in zip(scene.camera_im_id, scene.camera_T_wc, strict=True)})
            per_im: dict[int, list] = {}
            for tr in scene.tracks.values():
                measured = np.asarray(tr.measured, dtype=bool)
                n_meas = np.cumsum(measured.astype(np.int64))
                t_meas = np.asarray(tr.t)[measured]
                ages = np.full((len(n_meas), len(SUPPORT_K)), np.inf)
                for c, k in enumerate(SUPPORT_K):
                    ok = n_meas >= k
                    ages[ok, c] = np.asarray(tr.t)[ok] - t_meas[n_meas[ok] - k]
                for im, T, cov, n, a in zip(tr.im_id, tr.T_wo, tr.cov, n_meas, ages, strict=True):
                    per_im.setdefault(int(im), []).append((tr.obj_id, T, cov, int(n), a))
            for im, rows in per_im.items():
                T_wo = np.stack([r[1] for r in rows])
                vt, vr = ellipsoid_volumes(np.stack([r[2] for r in rows]))
                frames[(scene.scene_id, im)] = (np.stack([T_cw[im] @ T for T in T_wo]),
                                                np.array([r[0] for r in rows]), T_wo[:, :3, 3], vt, vr,
                                                np.array([r[3] for r in rows]), np.stack([r[4] for r in rows]))
        return cls(dict(sorted(frames.items())), {k: views[k] for k in sorted(frames)})

    def estimates(self, tau_t: float, tau_r: float, radius: Mapping[int, float], min_meas: int = 0,
                  suppress: bool = True, suppress_scale: float = 1.0, support: tuple[int, float] | None = None,
                  instances: Mapping[int, Mapping[int, int]] | None = None, sight_scale: float = 0.0
                  ) -> list[Estimate]:
        """The tracker's output rule (``tracker.output.output_flags``) at (tau_t, tau_r) with ``output.min_meas``
        = ``min_meas`` (0: the paper's rule); ``support`` (k, w), an ablation the tracker does not have: only
        tracks with at least k measurements (k in ``SUPPORT_K``) in the last w seconds are confident (the others
        neither output nor suppress, as unconfirmed tracks); ``instances`` (scene_id -> {obj_id: count}): the
        tracker's limit per label (``tracker run --scene-instances``); ``sight_scale``:
        ``output.suppress_line_of_sight``."""
        rule = OutputConfig(tau_t=tau_t, tau_r=tau_r, suppress=suppress, suppress_radius_scale=suppress_scale,
                            min_meas=min_meas, suppress_line_of_sight=sight_scale)
        col = None if support is None else SUPPORT_K.index(int(support[0]))
        out = []
        for (sid, im), (T_co, obj, pos, vt, vr, n, ages) in self.frames.items():
            if col is not None:  # stamps like k / 30 s do not difference exactly
                vt = np.where(ages[:, col] <= support[1] + 1e-9, vt, np.inf)
            if not ((vt < tau_t) & (vr < tau_r) & (n >= min_meas)).any():
                continue
            scores = confidence_scores(vt, vr, tau_t, tau_r)
            _, keep = output_flags(obj, pos, vt, vr, scores, rule, radius, n_meas=n,
                                   instances=None if instances is None else instances.get(sid, {}),
                                   viewpoint=self.viewpoints.get((sid, im)))
            out += [Estimate(sid, im, int(obj[i]), float(scores[i]), T_co[i], -1.0) for i in np.nonzero(keep)[0]]
        return out


def limit_results(estimates: Sequence[Estimate], instances: Mapping[int, Mapping[int, int]]) -> list[Estimate]:
    """``estimates`` with, per image and label, only as many as the scene holds instances of it
    (``tracker.output.limit_instances``; ``instances``: scene_id -> {obj_id: count}), the higher score first: the
    same knowledge given to a results file (the per-frame estimates, a tracker's output)."""
    from tracker.output import limit_instances

    pref = np.array([e.score for e in estimates], dtype=np.float64)
    by_image: dict[tuple[int, int], list[int]] = {}
    for i, e in enumerate(estimates):
        by_image.setdefault((e.scene_id, e.im_id), []).append(i)
    keep = np.zeros(len(estimates), dtype=bool)
    for (sid, _), idx in by_image.items():
        ix = np.array(idx)
        keep[ix] = limit_instances(np.array([estimates[i].obj_id for i in idx]), np.ones(len(ix), dtype=bool),
                                   pref[ix], instances.get(sid, {}))
    return [e for e, k in zip(estimates, keep, strict=True) if k]


def sweep_points(dataset: Path, make: Callable[[float, float], list[Estimate]], scene_ids: Sequence[int],
                 workers: int = 1, grid: Sequence[tuple[float, float]] = GRID, batch: int = 85,
                 ) -> list[OperatingPoint]:
    """Recall and precision on ``scene_ids`` of ``make(tau_t, tau_r)`` at every pair of ``grid`` (``batch``
    pairs per evaluation pass: the passes share renders and errors, memory stays bounded)."""
    points: list[OperatingPoint] = []
    for start in range(0, len(grid), batch):
        part = grid[start:start + batch]
        scores = recall_precision(dataset, [(f"t{tt:.3e}r{tr:.3e}", make(tt, tr)) for tt, tr in part],
                                  scene_ids, workers)
        points += [OperatingPoint(tt, tr, r, p) for (tt, tr), (r, p) in zip(part, scores, strict=True)]
    return points


def precision_at_recall(points: Sequence[OperatingPoint], recall: float) -> float | None:
    """The highest precision among points with recall >= ``recall`` (None when none reaches it)."""
    ok = [p.precision for p in points if p.recall >= recall]
    return max(ok) if ok else None


def recall_at_precision(points: Sequence[OperatingPoint], precision: float) -> float | None:
    """The highest recall among points with precision >= ``precision`` (None when none reaches it)."""
    ok = [p.recall for p in points if p.precision >= precision]
    return max(ok) if ok else None


def front_summary(points: Sequence[OperatingPoint], per_frame: tuple[float, float]) -> dict:
    """A front and what the paper's rule reads off it: precision at the per-frame recall, recall at the
    per-frame precision, and the gains over per-frame."""
    r0, p0 = per_frame
    pr, rp = precision_at_recall(points, r0), recall_at_precision(points, p0)
    return {"front": [[p.recall, p.precision, p.tau_t, p.tau_r] for p in pareto_front(points)],
            "precision_at_per_frame_recall": pr, "recall_at_per_frame_precision": rp,
            "precision_gain": None if pr is None else pr - p0, "recall_gain": None if rp is None else rp - r0}


def front_gap(ours: Sequence[OperatingPoint], theirs: Sequence[OperatingPoint], recalls: Sequence[float]
              ) -> list[tuple[float, float | None, float | None]]:
    """(recall, our best precision at >= recall, theirs) at each recall level."""
    return [(float(r), precision_at_recall(ours, r), precision_at_recall(theirs, r)) for r in recalls]


def figure(path: Path, title: str, per_frame: tuple[float, float], curves: Mapping[str, Sequence[Sequence[float]]],
           points: Mapping[str, tuple[float, float]], paper: Mapping[str, tuple[float, float]]) -> Path:
    """One recall-precision figure: per-frame point, fronts (``curves``: label -> [[recall, precision, ...]]),
    operating points (label -> (recall, precision)) and the paper's points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    styles = {"authors": "tab:red", "project": "tab:blue"}
    for label, front in curves.items():
        color = next((c for k, c in styles.items() if label.startswith(k)), None)
        if label.startswith(("project, ", "authors, ")) and not label.split(", ", 1)[1].startswith("true camera"):
            color = "tab:purple" if label.startswith("project") else "tab:orange"  # a candidate's own front
            if "instances" in label:  # the fronts told the scene's instances
                color = "tab:brown" if label.startswith("project") else "tab:orange"
        ls = "--" if "true camera" in label else "-"
        # the best precision reachable at recall r is that of the next front point at or above r: steps-pre
        ax.plot([f[0] for f in front], [f[1] for f in front], ls, color=color, drawstyle="steps-pre", label=label)
    for label, (r, p) in points.items():
        color = next((c for k, c in styles.items() if label.startswith(k)), "k")
        ax.plot(r, p, "o" if "recall" in label else "s", color=color, mfc="none", ms=8)
        ax.annotate(label, (r, p), fontsize=6, xytext=(4, 3), textcoords="offset points")
    for label, (r, p) in paper.items():
        ax.plot(r, p, "*", color="tab:green", ms=11)
        ax.annotate(label, (r, p), fontsize=6, xytext=(4, -8), textcoords="offset points", color="tab:green")
    ax.plot(*per_frame, "kx", ms=10, mew=2, label="per-frame")
    ax.set_xlim(max(0.0, per_frame[0] - 0.25), None)  # the fronts' low-recall ends say little
    ax.set_xlabel("recall (BOP AR)")
    ax.set_ylabel("precision")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    # below the axes, where it hides no front (the figure grows to hold it)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=2, frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130, metadata={"Software": None}, bbox_inches="tight")
    plt.close(fig)
    return path
