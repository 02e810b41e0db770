"""The online tracker: ``update`` at measurement rate, ``predict`` at any rate from any thread.

Thread safety: ``update`` builds a new immutable snapshot (a ``SnapshotBatch``: read-only stacked arrays) and
publishes it with one reference assignment, which is atomic in CPython. ``predict`` reads that reference once
and computes from it, so it never waits for a lock and never sees a half-updated tracker. Concurrent ``update``
calls are serialised by a lock that ``predict`` never takes.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import Counter
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import gtsam
import numpy as np

from posecore.geometry import rotation_error
from tracker.association import associate
from tracker.config import TrackerConfig
from tracker.covariance import (
    camera_cov,
    measurement_cov,
    measurement_covs,
    world_measurement_cov,
    world_measurement_covs,
)
from tracker.graph import GraphError, SmootherGraph, WindowGraph, add_many, make_graph
from tracker.inputs import update_args
from tracker.motion_models import motion_model
from tracker.snapshot import EMPTY_BATCH, SnapshotBatch, TrackSnapshot, predict_tracks
from tracker.types import Detection, TrackState

log = logging.getLogger("tracker")

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _stacked(items: list, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
    a = np.array(items, dtype=dtype).reshape(shape)
    a.setflags(write=False)
    return a


def _readonly(a: np.ndarray | None) -> np.ndarray | None:
    if a is None:
        return None
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def clean_pose(T: object, tol: float = 1e-3) -> np.ndarray | None:
    """A 4x4 float64 rigid transform with an exactly orthonormal rotation, or None when ``T`` is not finite, not
    4x4, has a bad last row, or its rotation is more than ``tol`` from a rotation matrix."""
    try:
        T = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None
    if T.shape != (4, 4):
        return None
    # the scalar checks on Python floats (the same IEEE operations as numpy's, without a numpy call each); a
    # finite sum means finite entries, only a NaN/inf (or an overflowing sum) takes the exact check
    r0, r1, r2, r3 = T.tolist()
    if not math.isfinite(sum(r0) + sum(r1) + sum(r2) + sum(r3)) and not np.isfinite(T).all():
        return None
    if max(abs(r3[0]), abs(r3[1]), abs(r3[2]), abs(r3[3] - 1.0)) > tol:  # = np.abs(T[3] - [0, 0, 0, 1]).max()
        return None
    R = T[:3, :3]
    if rotation_error(R) > tol:  # (T is finite and 4x4: is_rotation's other checks are done)
        return None
    m0, m1, m2 = gtsam.Rot3.ClosestTo(R).matrix().tolist()  # nearest rotation (SVD, in C++)
    return np.array([[*m0, r0[3]], [*m1, r1[3]], [*m2, r2[3]], [0.0, 0.0, 0.0, 1.0]])


_EYE3 = np.eye(3)


def clean_poses(Ts: Sequence[object], tol: float = 1e-3) -> list[np.ndarray | None]:
    """:func:`clean_pose` of each of ``Ts``, equal to it entry for entry (the same checks and the same nearest
    rotation), with the checks of a frame's detections stacked into a few array operations."""
    n = len(Ts)
    try:
        A = np.array(Ts, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        A = None
    if A is None or A.shape != (n, 4, 4):  # not all 4x4 numbers: one at a time
        return [clean_pose(T, tol) for T in Ts]
    if math.isfinite(A.sum()):  # a finite sum means finite entries
        finite = True
    else:
        finite = np.isfinite(A).all(axis=(1, 2))
        A = np.where(finite[:, None, None], A, np.eye(4))  # rejected anyway; keeps the checks free of inf
    R = A[:, :3, :3]
    # rotation_error, stacked (the same operations element by element)
    det = (R[:, 0, 0] * (R[:, 1, 1] * R[:, 2, 2] - R[:, 1, 2] * R[:, 2, 1])
           - R[:, 0, 1] * (R[:, 1, 0] * R[:, 2, 2] - R[:, 1, 2] * R[:, 2, 0])
           + R[:, 0, 2] * (R[:, 1, 0] * R[:, 2, 1] - R[:, 1, 1] * R[:, 2, 0]))
    err = np.maximum(np.abs(np.swapaxes(R, 1, 2) @ R - _EYE3).max(axis=(1, 2)), np.abs(det - 1.0))
    ok = (finite & ~(np.abs(A[:, 3] - _LAST_ROW).max(axis=1) > tol) & ~(err > tol)).tolist()
    keep = [i for i in range(n) if ok[i]]
    out = np.zeros((n, 4, 4))
    out[:, 3, 3] = 1.0
    out[:, :3, 3] = A[:, :3, 3]
    if keep:
        closest = gtsam.Rot3.ClosestTo
        out[keep, :3, :3] = [closest(R[i]).matrix() for i in keep]
    return [out[i] if ok[i] else None for i in range(n)]


_Snap = TrackSnapshot  # the old private name
_DETECTION_FIELDS = ("obj_id", "T_co", "n_px")  # required; ``score`` defaults to 1.0 as in Detection


class _Track:
    def __init__(self, track_id: int, obj_id: int, graph: SmootherGraph | WindowGraph, n_meas: int = 1):
        self.track_id = track_id
        self.obj_id = obj_id
        self.graph = graph
        self.n_meas = n_meas

    @property
    def t_last(self) -> float:
        return self.graph.estimate.t


class Tracker:
    """Multi-object pose tracker (the paper's method).

    ``config``: a ``TrackerConfig`` (e.g. ``load_preset("const-pose-recall")``). ``models_info``: obj_id ->
    ``posebop.models.ModelInfo`` (or anything with ``bounding_sphere_radius`` in metres, or a float radius); ids
    outside it are rejected. ``None`` accepts every id and disables same-label suppression. ``instances``:
    obj_id -> how many of that object the scene holds (what a BOP targets list tells a method; labels not in it
    are not output), so that no more valid tracks of a label are output than the scene has; ``None``: no limit.

    ``stats``: counters of what was processed and of every rejected or repaired input, and of every GTSAM
    failure (``graph_failures_*``: a track reset from its newest measurement, or dropped); each kind is also
    logged as a warning the first time and whenever its count reaches 10, 100, 1000, ... with the count.
    ``motion_noise_floored`` counts motion factors loosened by the conditioning floor (see
    ``motion.MAX_MOTION_STIFFNESS``; expected at kHz rates, not a fault).
    """

    def __init__(self, config: TrackerConfig, models_info: Mapping[int, object] | None = None,
                 instances: Mapping[int, int] | None = None):
        self.config = config
        self._instances = None if instances is None else {int(k): int(v) for k, v in instances.items()}
        self._radius: dict[int, float] | None = None
        if models_info is not None:
            self._radius = {int(k): float(getattr(v, "bounding_sphere_radius", v)) for k, v in models_info.items()}
        self.stats: Counter = Counter()
        self._tracks: dict[int, _Track] = {}
        self._next_id = 1
        self._t_last: float | None = None
        self._snapshot: SnapshotBatch = EMPTY_BATCH
        self._viewpoint: np.ndarray | None = None  # the camera centre of the latest frame taken (world, m)
        self._update_lock = threading.Lock()
        self._cam_cov = camera_cov(config.camera.sigma_t, config.camera.sigma_r)
        self._motion = motion_model(config.motion)
        self._fields = self._motion.snapshot_fields()
        self._no_score: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # n -> read-only (NaN, False) x n

    # ----------------------------------------------------------------- bookkeeping
    def _count(self, key: str, n: int = 1, msg: str = "") -> None:
        """Count a rejected or repaired input or a failure; warn the first time and each time the count
        reaches a power of ten, with the count, so that a stream degrading frame after frame cannot hide
        behind one warning."""
        before = self.stats[key]
        after = before + n
        self.stats[key] = after
        if before == 0 or len(str(after)) > len(str(before)):
            log.warning("tracker: %s: %d so far (Tracker.stats)%s", key, after, f"; latest: {msg}" if msg else "")

    @property
    def last_update_time(self) -> float | None:
        return self._t_last

    @property
    def n_tracks(self) -> int:
        return len(self._snapshot)

    @property
    def radius(self) -> dict[int, float] | None:
        """obj_id -> bounding-sphere radius (m), or None (every id accepted, no suppression)."""
        return self._radius

    def snapshot(self) -> SnapshotBatch:
        """The newest published state of every track, stacked (immutable; what ``predict`` extrapolates; a new
        object after each update that changed it). ``.snapshots()`` gives one record per track."""
        return self._snapshot

    # ----------------------------------------------------------------- validation
    def _valid_detections(self, detections: Sequence[Any]) -> list[tuple[int, np.ndarray, float, float]]:
        """The usable detections as (obj_id, clean T_co, n_px, score); every other one is counted (never raises:
        any object may come in, see ``tracker.inputs``)."""
        self.stats["detections"] += len(detections)
        # the fields first, then every pose checked at once; the checks below keep their order per detection
        fields = [type(d) is Detection or all(hasattr(d, f) for f in _DETECTION_FIELDS) for d in detections]
        cleaned = clean_poses([d.T_co for d, ok in zip(detections, fields, strict=True) if ok])
        good = [p for p in cleaned if p is not None]
        if good:
            # numpy's norm of a 3-vector is the same along an axis as alone (and is this, written out): every
            # distance in one call, every depth in one read
            t_co = np.array(good)[:, :3, 3]
            dists, depths = np.sqrt(np.add.reduce(t_co * t_co, axis=1)).tolist(), t_co[:, 2].tolist()
        else:
            dists = depths = []
        dists, depths = iter(dists), iter(depths)
        poses = iter(cleaned)
        out = []
        max_range = self.config.tracks.max_range
        for d, has_fields in zip(detections, fields, strict=True):
            if not has_fields:
                missing = [f for f in _DETECTION_FIELDS if not hasattr(d, f)]
                self._count("rejected_detection_missing_field",
                            msg=f"{type(d).__name__} without {', '.join(missing)}")
                continue
            T_co = next(poses)
            dist, depth = (next(dists), next(depths)) if T_co is not None else (math.nan, math.nan)
            try:
                obj_id = int(d.obj_id)
                integral = not isinstance(d.obj_id, (str, bytes)) and obj_id == d.obj_id  # not 1.5, not "1"
            except (TypeError, ValueError, OverflowError):
                integral = False
            if not integral:
                self._count("rejected_detection_bad_id", msg=f"obj_id {d.obj_id!r}")
                continue
            if self._radius is not None and obj_id not in self._radius:
                self._count("rejected_detection_unknown_id", msg=f"obj_id {obj_id}")
                continue
            if T_co is None:
                self._count("rejected_detection_bad_pose", msg="NaN/inf or not a rigid transform")
                continue
            if depth <= 0.0:  # T_co[2, 3]
                self._count("rejected_detection_behind_camera")
                continue
            if dist > max_range:
                # far beyond any estimator's range: the camera's rotation noise times the range would swamp
                # the measurement and condition the graph badly
                self._count("rejected_detection_beyond_max_range",
                            msg=f"{dist:.3g} m > tracks.max_range = {max_range:g} m")
                continue
            try:
                score = float(getattr(d, "score", 1.0))  # Detection's default
            except (TypeError, ValueError, OverflowError):
                score = math.nan
            if not math.isfinite(score):
                self._count("rejected_detection_bad_score")
                continue
            try:
                n_px = float(d.n_px)
            except (TypeError, ValueError, OverflowError):
                n_px = math.nan
            if not math.isfinite(n_px) or n_px < 0:
                self._count("repaired_detection_bad_n_px", msg="n_px not a finite number >= 0, using 0")
                n_px = 0.0
            out.append((obj_id, T_co, n_px, score))
        cap = self.config.tracks.max_detections_per_frame
        if len(out) > cap:
            self._count("dropped_detections_over_cap", len(out) - cap, msg=f"more than {cap} in one frame")
            out.sort(key=lambda x: -x[3])
            out = out[:cap]
        return out

    # ----------------------------------------------------------------- update
    def update(self, t: float, T_wc: np.ndarray, detections: Sequence[Detection] | Detection | None) -> None:
        """Process one frame: time ``t`` (s, strictly increasing, >= 0), measured camera pose ``T_wc`` (4x4, m),
        and the frame's detections (``T_co`` in this camera; a list, one ``Detection``, or None).

        Bad data never raises: a frame with a NaN/infinite/negative/non-increasing ``t`` or a ``T_wc`` that is
        not a finite rigid transform is skipped, a detection lacking a field, with a bad pose, an unknown id,
        beyond ``tracks.max_range`` ... is dropped; each is counted in ``stats`` with a warning. An argument of
        the wrong kind (``t`` a string, ``T_wc`` None, ``detections`` a number) is a programmer error and raises
        ``TypeError`` before anything changes (see ``tracker.inputs``). The last update time advances only when
        a frame is accepted, so a corrected retry at the same ``t`` is taken."""
        t, T_wc, detections = update_args(t, T_wc, detections)  # may raise TypeError: nothing changed yet
        with self._update_lock:
            self.stats["frames"] += 1
            if not math.isfinite(t) or t < 0.0:
                self._count("rejected_frame_bad_time", msg=f"t = {t}")
                return
            if self._t_last is not None and t <= self._t_last:
                key = "rejected_frame_repeated_time" if t == self._t_last else "rejected_frame_out_of_order"
                self._count(key, msg=f"t = {t} after {self._t_last}")
                return
            T_wc = clean_pose(T_wc)
            if T_wc is None:
                self._count("rejected_frame_bad_camera", msg="camera pose NaN/inf or not a rigid transform")
                return
            dets = self._valid_detections(detections)  # never raises
            self._t_last = t  # the frame is accepted
            if not dets:
                self.stats["empty_frames"] += 1
            if self.config.method == "passthrough":
                self._passthrough(t, T_wc, dets)
                return
            self._associate_and_update(t, T_wc, dets)
            self._drop_old(t)
            self._viewpoint = T_wc[:3, 3]  # where this frame was seen from (T_wc is clean_pose's own array)
            self._viewpoint.setflags(write=False)
            self._publish()

    def _passthrough(self, t: float, T_wc: np.ndarray, dets) -> None:
        snaps = []
        for obj_id, T_co, n_px, score in dets:
            cov = world_measurement_cov(T_co, measurement_cov(T_co, n_px, self.config.covariance), self._cam_cov)
            snaps.append(TrackSnapshot(self._next_id, obj_id, t, _readonly(T_wc @ T_co), _readonly(cov), {}, 1,
                                       score))
            self._next_id += 1
        self._snapshot = SnapshotBatch.of(snaps, self._fields)

    def _associate_and_update(self, t: float, T_wc: np.ndarray, dets) -> None:
        cfg = self.config
        by_label: dict[int, list[int]] = {}
        for i, d in enumerate(dets):
            by_label.setdefault(d[0], []).append(i)
        tracks_by_label: dict[int, list[_Track]] = {}
        for tr in self._tracks.values():
            tracks_by_label.setdefault(tr.obj_id, []).append(tr)
        gate_r = math.radians(cfg.association.gate_r_deg)
        derivatives = self._motion.derivatives
        if not dets:
            return
        # every detection's world pose and covariance at once (stacked; equal to the per-detection functions)
        T_co_all = np.array([d[1] for d in dets])  # (n, 4, 4), as np.stack
        T_meas_all = T_wc @ T_co_all
        covs_all = world_measurement_covs(
            T_co_all, measurement_covs(T_co_all, np.array([d[2] for d in dets]), cfg.covariance), self._cam_cov)
        steps = []  # per label: (tracks, their measurements, their covariances), the unmatched measurements
        for obj_id, idx in by_label.items():
            if len(idx) == len(dets):  # one label: its rows are all of them, in order
                T_meas, covs = T_meas_all, covs_all
            else:
                T_meas, covs = T_meas_all[idx], covs_all[idx]
            tracks = tracks_by_label.get(obj_id, [])
            pairs: list[tuple[int, int]] = []
            if tracks:
                ests = [tr.graph.estimate for tr in tracks]
                T_pred = self._motion.extrapolate_poses(
                    np.array([e.T_wo for e in ests]), [np.array([e.motion[d] for e in ests]) for d in derivatives],
                    np.array([t - e.t for e in ests]))
                info = np.linalg.inv(covs)
                k = cfg.association.established_min_meas
                pairs = associate(T_pred, T_meas, info, cfg.association.gate_t, gate_r, cfg.association.assignment,
                                  np.array([tr.n_meas >= k for tr in tracks]) if k > 0 else None)
            matched = {mi for mi, _ in pairs}
            steps.append(([tracks[ti] for _, ti in pairs], [T_meas[mi] for mi, _ in pairs],
                          [covs[mi] for mi, _ in pairs],
                          [(obj_id, T_meas[mi], covs[mi]) for mi in range(len(idx)) if mi not in matched]))
        # Labels are independent: every label's tracks can be updated in one add_many (one batch across the
        # frame), then the new tracks made, in the same order, unless the track cap could bind this frame (a
        # track dropped by a failure would then free a place for a later label's new track, as label by label)
        if len(self._tracks) + sum(len(step[3]) for step in steps) <= cfg.tracks.max_tracks:
            steps = [([tr for step in steps for tr in step[0]], [T for step in steps for T in step[1]],
                      [c for step in steps for c in step[2]], [new for step in steps for new in step[3]])]
        for tracks, T_wo, covs, new in steps:
            if tracks:
                self._add_to_tracks(tracks, t, T_wo, covs)
            for obj_id, T, cov in new:
                self._new_track(obj_id, t, T, cov)

    def _add_to_tracks(self, tracks: list[_Track], t: float, T_wo: list[np.ndarray], covs: list[np.ndarray]) -> None:
        """Each track's graph updated with its measurement (``graph.add_many``: the same as one ``add`` after
        another, faster); a track whose graph fails is reset from its measurement, or dropped."""
        floored = [tr.graph.n_floored for tr in tracks]
        results = add_many([tr.graph for tr in tracks], t, T_wo, covs)
        for tr, before, res, T, cov in zip(tracks, floored, results, T_wo, covs, strict=True):
            if isinstance(res, GraphError):
                self._reset_track(tr, t, T, cov, res)
                continue
            tr.n_meas += 1
            self.stats["associated"] += 1
            if tr.graph.n_floored > before:
                self.stats["motion_noise_floored"] += tr.graph.n_floored - before

    def _add_to_track(self, tr: _Track, t: float, T_wo: np.ndarray, cov: np.ndarray) -> None:
        self._add_to_tracks([tr], t, [T_wo], [cov])

    def _reset_track(self, tr: _Track, t: float, T_wo: np.ndarray, cov: np.ndarray, exc: GraphError) -> None:
        self._count("graph_failures_track_reset", msg=str(exc).splitlines()[0] if str(exc) else "")
        try:
            tr.graph = make_graph(self.config, t, T_wo, cov, phase=tr.track_id)
            tr.n_meas = 1
        except GraphError:
            self._count("graph_failures_track_dropped")
            del self._tracks[tr.track_id]

    def _new_track(self, obj_id: int, t: float, T_wo: np.ndarray, cov: np.ndarray) -> None:
        if len(self._tracks) >= self.config.tracks.max_tracks:
            self._count("rejected_new_track_over_cap", msg=f"{self.config.tracks.max_tracks} tracks")
            return
        try:
            graph = make_graph(self.config, t, T_wo, cov, phase=self._next_id)
        except GraphError as exc:
            self._count("graph_failures_new_track", msg=str(exc).splitlines()[0] if str(exc) else "")
            return
        self._tracks[self._next_id] = _Track(self._next_id, obj_id, graph)
        self._next_id += 1
        self.stats["tracks_created"] += 1

    def _drop_old(self, t: float) -> None:
        max_age = self.config.tracks.max_unseen_s
        for tid in [tid for tid, tr in self._tracks.items() if t - tr.t_last > max_age]:
            del self._tracks[tid]
            self.stats["tracks_dropped"] += 1

    def _publish(self) -> None:
        # the tracks' estimates stacked straight into a SnapshotBatch (what SnapshotBatch.of makes of their
        # TrackSnapshot records, without building them): the integer fields in one array, the score fields
        # (NaN, False: no passthrough rows) shared between snapshots with the same number of tracks
        tracks = list(self._tracks.values())
        ests = [tr.graph.estimate for tr in tracks]
        n = len(ests)
        motion = {name: _stacked([e.motion[name] for e in ests], (n, *shape)) for name, shape in self._fields}
        ints = np.array([[tr.track_id for tr in tracks], [tr.obj_id for tr in tracks], [tr.n_meas for tr in tracks]],
                        dtype=np.int64).reshape(3, n)
        ints.setflags(write=False)
        no_score = self._no_score.get(n)
        if no_score is None:
            no_score = self._no_score[n] = (_stacked([math.nan] * n, (n,)), _stacked([False] * n, (n,), bool))
        self._snapshot = SnapshotBatch(  # atomic publication
            ints[0], ints[1], _stacked([e.t for e in ests], (n,)), _stacked([e.T_wo for e in ests], (n, 4, 4)),
            _stacked([e.cov for e in ests], (n, 6, 6)), MappingProxyType(motion), no_score[0], no_score[1], ints[2],
            self._viewpoint)

    # ----------------------------------------------------------------- predict
    def window_poses(self) -> dict[int, list[tuple[float, np.ndarray]]]:
        """track id -> (time s, pose T_wo 4x4) of each state on the track's horizon, oldest first: the states of
        past measurements as the smoother now estimates them, later measurements included. ``predict`` gives
        the newest state only; this is what an offline pass with look-ahead would output for the earlier ones.
        Empty for per-frame passthrough (it keeps no states)."""
        with self._update_lock:
            return {tid: tr.graph.window_poses() for tid, tr in self._tracks.items()}

    def predict(self, t: float) -> list[TrackState]:
        """Every live track extrapolated to time ``t`` (s) with its motion model: pose, covariance (grown for
        the time since its last measurement), confidence, validity after suppression and score. Times before a
        track's last state are not extrapolated backwards. A NaN or infinite ``t`` raises ``ValueError`` (a
        non-number ``TypeError``): there is no valid extrapolation to it. Lock-free; safe from any thread (but
        it shares the GIL with ``update``: for a control loop that must not wait for GTSAM, use
        ``tracker.realtime.RealtimeTracker``). See :func:`tracker.snapshot.predict_tracks`."""
        return predict_tracks(self._snapshot, t, self.config, self._radius, self._instances)
