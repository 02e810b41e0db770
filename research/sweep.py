"""Tracker runs and their threshold sweeps: runs of configurations on an engine, every track state of a run
stored so that any output rule (tau_t, tau_r, min_meas) can be re-applied exactly, and the recall and precision
of each rule of the grid."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.formats.tracks import iter_scenes
from posebop.results import Estimate
from posecore.cli import Progress
from posecore.engine import Engine, as_engine, thread_env
from posecore.errors import UserError
from posecore.geometry import invert
from research.operating_point import OperatingPoint
from tracker.config import OutputConfig, TrackerConfig
from tracker.output import close_pairs, confidence_scores, ellipsoid_volumes, output_flags

# Covariance-volume thresholds swept (sqrt(det) of the 3x3 blocks): a static object tracked for 1 s reaches
# ~1e-10 m^3 and ~1e-7 rad^3, a fresh track ~1e-6 m^3 and ~1e-3 rad^3. Rounded to 3 significant digits so that a
# threshold written into a tuned config reads back as the very float the row was scored with.
TAU_T_GRID = tuple(float(f"{x:.3g}") for x in np.logspace(-10.5, -3.5, 9))  # m^3
TAU_R_GRID = tuple(float(f"{x:.3g}") for x in np.logspace(-8.0, -1.0, 9))  # rad^3
# Confirmation counts (``output.min_meas``) swept with the thresholds: a track outputs only from that many
# measurements on. Most tracks started by a gross error end within a few frames while their first states can
# already be under the thresholds; the count is the largest lever on precision the authors-oracle ablation found.
MIN_MEAS_GRID = (0, 5, 10)


# ------------------------------------------------------------------------------------ stored tracker runs
@dataclass
class TrackOutputs:
    """Every track state of one or more runs, per frame: enough to re-apply any output thresholds.

    ``frames[(scene_id, im_id)]`` = (T_co (n,4,4) in the frame's camera, obj_ids (n,), world positions (n,3),
    vol_t (n,), vol_r (n,), measurements of each track so far (n,)), tracks in id order, frames sorted;
    ``viewpoints[(scene_id, im_id)]``: the world position of that frame's camera (what the line-of-sight
    duplicate rule measures from).
    Computed with the same operations as the tracker's ``predict`` and ``run_dataset``, so that :meth:`estimates`
    gives the very floats ``tracker run`` writes at those thresholds.
    """

    frames: dict[tuple[int, int], tuple] = field(default_factory=dict)
    viewpoints: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    _flat: tuple | None = field(default=None, init=False, repr=False, compare=False)
    _pairs: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def from_h5(cls, paths: Path | Sequence[Path], scene_ids: Sequence[int] | None = None) -> TrackOutputs:
        frames: dict[tuple[int, int], tuple] = {}
        views: dict[tuple[int, int], np.ndarray] = {}
        for path in [paths] if isinstance(paths, (str, Path)) else paths:
            for scene in iter_scenes(path, scene_ids):
                sid = scene.scene_id
                T_cw = {int(i): invert(T) for i, T in zip(scene.camera_im_id, scene.camera_T_wc, strict=True)}
                views.update({(sid, int(i)): T[:3, 3] for i, T in zip(scene.camera_im_id, scene.camera_T_wc,
                                                                         strict=True)})
                per_im: dict[int, list] = {}
                for tr in scene.tracks.values():  # track-id order, as predict
                    n_meas = np.cumsum(np.asarray(tr.measured, dtype=np.int64))
                    for im, T, cov, n in zip(tr.im_id, tr.T_wo, tr.cov, n_meas, strict=True):
                        per_im.setdefault(int(im), []).append((tr.obj_id, T, cov, int(n)))
                for im, rows in per_im.items():
                    T_wo = np.stack([r[1] for r in rows])
                    cov = np.stack([r[2] for r in rows])
                    vt, vr = ellipsoid_volumes(cov)  # the tracker's own output volumes
                    T_co = np.stack([T_cw[im] @ T for T in T_wo])
                    frames[(sid, im)] = (T_co, np.array([r[0] for r in rows]), T_wo[:, :3, 3], vt, vr,
                                         np.array([r[3] for r in rows], dtype=np.int64))
        return cls(dict(sorted(frames.items())), {k: views[k] for k in sorted(frames)})

    def subset(self, scene_ids: Sequence[int]) -> TrackOutputs:
        """The states of ``scene_ids`` only."""
        keep = set(scene_ids)
        return TrackOutputs({k: v for k, v in self.frames.items() if k[0] in keep},
                            {k: v for k, v in self.viewpoints.items() if k[0] in keep})

    def estimates(self, tau_t: float, tau_r: float, radius: dict[int, float], suppress_duplicates: bool = True,
                  suppress_scale: float = 1.0, min_meas: int = 0, sight_scale: float = 0.0) -> list[Estimate]:
        """The tracker's output at thresholds (tau_t, tau_r) and confirmation count ``min_meas``: confident
        tracks, same-label duplicates suppressed, scored as the tracker scores them (``time`` -1).

        Over all frames at once (a sweep calls this for every rule of its grid): the thresholds and scores are
        element-wise, and the tracker's output rule (:func:`tracker.output.output_flags`) runs on the frames where
        suppression can act (two confident tracks of one label within its radius); elsewhere it keeps every
        confident track. The same estimates, in the same order, as the rule applied frame by frame.
        ``sight_scale``: ``output.suppress_line_of_sight``."""
        keys, starts, frame_of, T_co, obj, vt, vr, n = self._flattened()
        keep = (vt < tau_t) & (vr < tau_r) & (n >= min_meas)
        if suppress_duplicates:
            rule = OutputConfig(tau_t=tau_t, tau_r=tau_r, suppress=True, suppress_radius_scale=suppress_scale,
                                min_meas=min_meas, suppress_line_of_sight=sight_scale)
            a, b = self._close_pairs(radius, suppress_scale, sight_scale)
            for f in np.unique(frame_of[a[keep[a] & keep[b]]]).tolist():  # a confident pair: the rule can act
                lo, hi = starts[f], starts[f + 1]
                _, fo, fpos, fvt, fvr, fn = self.frames[keys[f]]
                scores = confidence_scores(fvt, fvr, tau_t, tau_r)
                keep[lo:hi] = output_flags(fo, fpos, fvt, fvr, scores, rule, radius, n_meas=fn,
                                           viewpoint=self.viewpoints.get(keys[f]))[1]
        idx = np.nonzero(keep)[0]
        scores = confidence_scores(vt[idx], vr[idx], tau_t, tau_r)
        return [Estimate(*keys[frame_of[i]], int(obj[i]), float(sc), T_co[i], -1.0)
                for i, sc in zip(idx.tolist(), scores.tolist(), strict=True)]

    def _flattened(self) -> tuple:
        """Every stored state in one array per field, frames in order, tracks in order within a frame: (frame keys,
        each frame's first row and one past its last, each row's frame, T_co, obj_ids, vol_t, vol_r, n_meas)."""
        if self._flat is None:
            keys = list(self.frames)
            counts = np.array([len(self.frames[k][1]) for k in keys], dtype=np.int64)
            starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            cols = [np.concatenate([self.frames[k][c] for k in keys]) if keys else np.zeros((0, 4, 4) if c == 0 else 0)
                    for c in (0, 1, 3, 4, 5)]
            self._flat = (keys, starts, np.repeat(np.arange(len(keys)), counts), *cols)
        return self._flat

    def _close_pairs(self, radius: dict[int, float], scale: float, sight_scale: float = 0.0
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Rows (of :meth:`_flattened`) of every pair of same-label tracks of one frame within the suppression
        radius or on one line of sight (:func:`tracker.output.close_pairs`), as two index arrays."""
        key = (tuple(sorted(radius.items())), scale, sight_scale)
        if key not in self._pairs:
            _, starts, *_ = self._flattened()
            pairs = [(starts[f] + i, starts[f] + j) for f, k in enumerate(self.frames)
                     for i, j in close_pairs(self.frames[k][1], self.frames[k][2], radius, scale,
                                             self.viewpoints.get(k), sight_scale)]
            self._pairs[key] = (np.array([p[0] for p in pairs], dtype=np.int64),
                                np.array([p[1] for p in pairs], dtype=np.int64))
        return self._pairs[key]

    def estimates_of(self, cfg: TrackerConfig, radius: dict[int, float]) -> list[Estimate]:
        """The output of ``cfg`` (its thresholds and suppression) from these states. The stored states hold no
        last-measured volumes, so the options that need them (``output.hold_s``, ``output.suppress_prefer``)
        are refused: run such a config with ``tracker run``."""
        o = cfg.output
        if o.hold_s > 0.0 or o.suppress_prefer != OutputConfig.suppress_prefer:
            raise UserError(f"{cfg.name}: re-thresholding stored runs applies the paper's output rule and the "
                            "confirmation count only (output.hold_s 0, output.suppress_prefer confidence); track "
                            "with this config instead")
        return self.estimates(o.tau_t, o.tau_r, radius, o.suppress, o.suppress_radius_scale, o.min_meas,
                              o.suppress_line_of_sight)


# ------------------------------------------------------------------------------------------- evaluation
def recall_precision(dataset: Path, items: Sequence[Path | tuple[str, Sequence[Estimate]]],
                     scene_ids: Sequence[int], workers: int | Engine) -> list[tuple[float, float]]:
    """(recall, precision) of each item (a results CSV or named estimates), in order, one evaluation pass
    (shared renders and error cache); ``workers``: local processes or an engine, one scene per task."""
    from poseeval.scoring import EvalSettings, evaluate

    if not items:
        return []
    engine = as_engine(workers)
    settings = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scene_ids), workers=engine.workers)
    summaries = [r.summary() for r in evaluate(Path(dataset), list(items), settings, engine=engine)]
    return [(s["AR"], s["precision"]) for s in summaries]


def output_grid() -> list[tuple[float, float, int]]:
    """The output rules swept: (tau_t, tau_r, min_meas)."""
    return [(tt, tr, n) for n in MIN_MEAS_GRID for tt in TAU_T_GRID for tr in TAU_R_GRID]


def _grid_estimates(outputs: TrackOutputs, radius: dict[int, float]) -> list[tuple[str, list[Estimate]]]:
    return [(f"t{tt:.3e}r{tr:.3e}n{n}", outputs.estimates(tt, tr, radius, min_meas=n)) for tt, tr, n in output_grid()]


def sweeps(dataset: Path, outputs: Sequence[TrackOutputs], radius: dict[int, float], scene_ids: Sequence[int],
           workers: int = 2, extra: Sequence[tuple[str, Sequence[Estimate]]] = (), batch: int = 4,
           ) -> tuple[list[list[OperatingPoint]], list[tuple[float, float]]]:
    """Recall and precision on ``scene_ids`` at every (tau_t, tau_r, min_meas) of the grid for each of
    ``outputs`` (evaluated ``batch`` runs per pass: fewer passes, bounded memory), and the scores of ``extra``."""
    grid = output_grid()
    points: list[list[OperatingPoint]] = []
    extra_scores: list[tuple[float, float]] = []
    subs = [o.subset(scene_ids) for o in outputs]
    for start in range(0, max(len(subs), 1), batch):
        chunk = subs[start:start + batch]
        items: list = [] if start else list(extra)
        for o in chunk:
            items += _grid_estimates(o, radius)
        scores = recall_precision(dataset, items, scene_ids, workers)
        if not start:
            extra_scores, scores = scores[:len(extra)], scores[len(extra):]
        for k in range(len(chunk)):
            part = scores[k * len(grid):(k + 1) * len(grid)]
            points.append([OperatingPoint(tt, tr, r, p, n) for (tt, tr, n), (r, p) in zip(grid, part, strict=True)])
    return points, extra_scores


def sweep(dataset: Path, outputs: TrackOutputs, radius: dict[int, float], scene_ids: Sequence[int],
          workers: int = 2) -> list[OperatingPoint]:
    """Recall and precision on ``scene_ids`` at every (tau_t, tau_r) of the grid."""
    return sweeps(dataset, [outputs], radius, scene_ids, workers)[0][0]


# ----------------------------------------------------------------------------------------- tracker runs
def _track(job: tuple) -> tuple[str, int, float, float]:
    """One ``run_dataset`` call (a worker process's job): (h5 path, frames, seconds, update median ms)."""
    from tracker.offline import run_dataset

    dataset, detections, cfg, csv, scene_ids = job
    t0 = time.perf_counter()
    s = run_dataset(dataset, detections, cfg, csv, scene_ids=list(scene_ids))
    med = float(np.median(s.update_times)) * 1e3 if s.update_times else float("nan")
    return str(Path(csv).with_suffix(".h5")), s.frames, time.perf_counter() - t0, med


def run_configs(dataset: Path, jobs: Sequence[tuple[str, Path, TrackerConfig]], out_dir: Path,
                scene_ids: Sequence[int], workers: int | Engine, log: Callable[[str], None],
                progress: Progress | None = None) -> dict[str, Path]:
    """Track ``scene_ids`` with each ``(tag, detections, config)``, one run per engine task (``workers``: local
    processes, or an engine, whose workers write the runs into ``out_dir``, so they must see it);
    returns tag -> HDF5 of the run (``run_dataset``'s trajectories and covariances). ``progress(runs done,
    runs)`` after each run of this batch."""
    out_dir.mkdir(parents=True, exist_ok=True)
    args = [(Path(dataset), Path(det), cfg, out_dir / f"{tag}_{Path(dataset).name}-test.csv", tuple(scene_ids))
            for tag, det, cfg in jobs]
    engine = as_engine(workers)
    engine.check_shared(out_dir)
    finished = 0

    def one_done(*_) -> None:
        nonlocal finished
        finished += 1
        if progress is not None:
            progress(finished, len(args))

    done = engine.map(_track, args, env=thread_env(1), label=lambda a: f"tracker run {Path(a[3]).stem}",
                      on_done=one_done)
    out = {}
    for (tag, _, _), (h5, frames, secs, med) in zip(jobs, done, strict=True):
        log(f"  {tag}: {frames} frames of scenes {list(scene_ids)} tracked in {secs:.1f} s (update median "
            f"{med:.2f} ms)")
        out[tag] = Path(h5)
    return out
