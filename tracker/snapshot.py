"""What ``predict`` needs of a track, and ``predict`` itself as a pure function of it.

``Tracker.predict`` (in-process) and ``RealtimeTracker.predict`` (snapshot read from shared memory) both call
:func:`predict_tracks`, so they give the same results from the same snapshot. It works on a
:class:`SnapshotBatch` (every track's state stacked into arrays, built once per published snapshot) and is
vectorised over tracks (the motion model's ``extrapolate_batch``): numpy only, no GTSAM, no per-track Python
beyond building the ``TrackState`` records.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from tracker.config import TrackerConfig
from tracker.inputs import predict_time
from tracker.motion_models import motion_model
from tracker.output import confidence_scores, ellipsoid_volumes, output_flags
from tracker.types import TrackState


@dataclass(frozen=True)
class TrackSnapshot:
    """Immutable newest state of one track (what ``predict`` extrapolates). ``t``: time of the state (s);
    ``T_wo``/``cov``: pose and its 6x6 covariance; ``motion``: the motion model's snapshot fields (e.g. the body
    twist ``twist`` and its covariance ``cov_twist``; empty for constant pose and passthrough); ``score``: set
    for per-frame passthrough only (the detection's score; the pose is then reported as is)."""

    track_id: int
    obj_id: int
    t: float
    T_wo: np.ndarray
    cov: np.ndarray
    motion: Mapping[str, np.ndarray]
    n_meas: int
    score: float | None = None

    @property
    def twist(self) -> np.ndarray | None:
        return self.motion.get("twist")

    @property
    def cov_twist(self) -> np.ndarray | None:
        return self.motion.get("cov_twist")


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class SnapshotBatch:
    """Every track's state stacked (n tracks; read-only arrays): ids, ``t`` (n,), ``T_wo`` (n, 4, 4), ``cov``
    (n, 6, 6), ``motion`` (the motion model's snapshot fields stacked, e.g. ``twist`` (n, 6) and ``cov_twist``
    (n, 6, 6); zero for passthrough rows), ``score`` (n,; passthrough, NaN otherwise), ``has_score``,
    ``n_meas``; ``viewpoint``: the world position (3,) of the camera of the latest frame the tracker took, for
    the line-of-sight duplicate rule (``output.suppress_line_of_sight``), or None."""

    track_id: np.ndarray
    obj_id: np.ndarray
    t: np.ndarray
    T_wo: np.ndarray
    cov: np.ndarray
    motion: Mapping[str, np.ndarray]
    score: np.ndarray
    has_score: np.ndarray
    n_meas: np.ndarray
    viewpoint: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @staticmethod
    def of(snaps: Sequence[TrackSnapshot],
           fields: Sequence[tuple[str, tuple[int, ...]]] = ()) -> SnapshotBatch:
        """Stack ``snaps``; ``fields``: (name, shape) of the motion model's snapshot fields
        (``MotionModel.snapshot_fields()``), zero where a snapshot has none (passthrough)."""
        n = len(snaps)
        has_sc = np.array([s.score is not None for s in snaps], dtype=bool)
        motion = {}
        for name, shape in fields:
            a = np.zeros((n, *shape))
            for i, s in enumerate(snaps):
                if name in s.motion:
                    a[i] = s.motion[name]
            motion[name] = _ro(a)
        return SnapshotBatch(
            _ro(np.array([s.track_id for s in snaps], dtype=np.int64)),
            _ro(np.array([s.obj_id for s in snaps], dtype=np.int64)),
            _ro(np.array([s.t for s in snaps], dtype=np.float64)),
            _ro(np.array([s.T_wo for s in snaps], dtype=np.float64).reshape(n, 4, 4)),
            _ro(np.array([s.cov for s in snaps], dtype=np.float64).reshape(n, 6, 6)),
            MappingProxyType(motion),
            _ro(np.array([s.score if s.score is not None else np.nan for s in snaps], dtype=np.float64)),
            _ro(has_sc), _ro(np.array([s.n_meas for s in snaps], dtype=np.int64)))

    def subset(self, keep: np.ndarray) -> SnapshotBatch:
        """The tracks where ``keep`` (bool (n,) or indices) holds, e.g. ``batch.obj_id == label``: a caller that
        needs one label's tracks at 1 kHz predicts only those (same-label suppression makes the result for that
        label the same as from the whole batch)."""
        return SnapshotBatch(_ro(self.track_id[keep]), _ro(self.obj_id[keep]), _ro(self.t[keep]), _ro(self.T_wo[keep]),
                             _ro(self.cov[keep]), MappingProxyType({k: _ro(v[keep]) for k, v in self.motion.items()}),
                             _ro(self.score[keep]), _ro(self.has_score[keep]), _ro(self.n_meas[keep]),
                             self.viewpoint)

    def snapshots(self) -> tuple[TrackSnapshot, ...]:
        """Back to one record per track (passthrough rows without motion fields)."""
        return tuple(TrackSnapshot(int(self.track_id[i]), int(self.obj_id[i]), float(self.t[i]), self.T_wo[i],
                                   self.cov[i],
                                   {} if self.has_score[i] else {k: v[i] for k, v in self.motion.items()},
                                   int(self.n_meas[i]), float(self.score[i]) if self.has_score[i] else None)
                     for i in range(len(self)))


EMPTY_BATCH = SnapshotBatch.of(())


def predict_tracks(snaps: SnapshotBatch | Sequence[TrackSnapshot], t: float, config: TrackerConfig,
                   radius: Mapping[int, float] | None, instances: Mapping[int, int] | None = None
                   ) -> list[TrackState]:
    """Every track of ``snaps`` extrapolated to time ``t`` (s) with the motion model of ``config``: pose,
    covariance (grown for the time since its last state), confidence, validity after same-label suppression
    (when ``radius``, obj_id -> bounding-sphere radius in m, is given), the limit of ``instances`` per label
    (obj_id -> how many the scene holds; ``tracker.output.limit_instances``) and score. Times before a track's state
    are not extrapolated backwards. Passthrough tracks (with a score) are reported as they are. Raises
    ``ValueError`` for a NaN or infinite ``t`` and ``TypeError`` for a non-number (``tracker.inputs``)."""
    t = predict_time(t)  # before the empty case: the contract does not depend on the tracks
    b = snaps if isinstance(snaps, SnapshotBatch) else SnapshotBatch.of(snaps)
    n = len(b)
    if n == 0:
        return []
    cfg = config
    dt = np.where(b.has_score, 0.0, np.maximum(t - b.t, 0.0))
    T, cov, twist = motion_model(cfg.motion).extrapolate_batch(b.T_wo, b.cov, b.motion, dt)
    vt, vr = ellipsoid_volumes(cov)
    tau_t, tau_r = cfg.output.tau_t, cfg.output.tau_r
    score = np.where(b.has_score, b.score, confidence_scores(vt, vr, tau_t, tau_r))
    if cfg.method == "passthrough":  # the estimates are reported as they are
        conf = valid = b.has_score | ((vt < tau_t) & (vr < tau_r))
    else:
        # volumes at the last state, for the hold through missed detections
        vt0, vr0 = ellipsoid_volumes(b.cov) if cfg.output.hold_s > 0.0 else (None, None)
        conf, valid = output_flags(b.obj_id, T[:, :3, 3], vt, vr, score, cfg.output, radius, vt0, vr0, dt, b.n_meas,
                                   instances, b.viewpoint)
    tl, vtl, vrl, cl, vl, sl = b.t.tolist(), vt.tolist(), vr.tolist(), conf.tolist(), valid.tolist(), score.tolist()
    ids, objs, nm = b.track_id.tolist(), b.obj_id.tolist(), b.n_meas.tolist()
    return [TrackState(ids[i], objs[i], t, T[i], cov[i], vtl[i], vrl[i], cl[i], vl[i], sl[i], tl[i], nm[i],
                       twist[i]) for i in range(n)]
