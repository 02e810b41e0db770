"""What the controller is handed as the object's pose, apart from the loop: the tracker's prediction cached per
update (:class:`TrackerReference`), the per-frame baseline with a jump limiter (:class:`JumpLimiter`), the
smooth blend of a new reference from the old one (:class:`Blend`), and libfranka's torque-rate limiter
(:func:`limit_rate`).

The tracker's state only changes when an update is taken (every estimate, 5 Hz here), and its prediction between
two updates is a closed-form function of time (the motion model's ``extrapolate_batch``: numpy, no GTSAM). So the
prediction of the label's tracks is computed once per update for every control tick up to the next one, in one
vectorised call, and each tick looks its row up instead of paying numpy's per-call overhead ~20 times a tick."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from posecore.geometry import invert, rotation_angle, so3_exp, so3_log

if TYPE_CHECKING:  # the config imports the strategies, which use this module
    from pandaloop.config import JumpLimiterConfig


def _exp6(xi: np.ndarray) -> np.ndarray:
    """4x4 ``Exp(xi)`` of a twist ``[omega; v]`` (pinocchio's C++ ``exp6``: a few microseconds)."""
    import pinocchio as pin

    return pin.exp6(np.concatenate([xi[3:], xi[:3]])).homogeneous


def _log6(T: np.ndarray) -> np.ndarray:
    """Twist ``[omega; v]`` of a 4x4 pose (pinocchio's ``log6``)."""
    import pinocchio as pin

    v = pin.log6(pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())).vector
    return np.concatenate([v[3:], v[:3]])


class Blend:
    """A new reference reached smoothly from the old one: ``T(t) = T_new(t) Exp(s(t) xi)`` with ``xi`` the
    offset of the old reference from the new one at the switch and ``s`` falling from 1 to 0 over ``duration``
    s along a smoothstep (zero rate at both ends), so the controller sees no step. The new reference may move
    (the tracker's extrapolation); its own motion is kept. ``duration = 0``: a step."""

    def __init__(self, duration: float):
        self.duration = float(duration)
        self._xi: np.ndarray | None = None
        self._t0 = 0.0

    def start(self, t: float, T_old: np.ndarray | None, T_new: np.ndarray) -> None:
        """At ``t`` the reference becomes ``T_new`` (its value at ``t``), coming from ``T_old`` (None: none)."""
        if T_old is None or self.duration <= 0.0:
            self._xi = None
            return
        self._xi, self._t0 = _log6(invert(T_new) @ T_old), float(t)

    def apply(self, t: float, T_new: np.ndarray) -> np.ndarray:
        """The blended reference at ``t`` for the new reference's value ``T_new`` there."""
        if self._xi is None:
            return T_new
        u = (t - self._t0) / self.duration
        if u >= 1.0:
            self._xi = None
            return T_new
        s = 1.0 - u * u * (3.0 - 2.0 * u)
        return T_new @ _exp6(s * self._xi)


def limit_rate(tau: np.ndarray, tau_prev: np.ndarray | None, max_rate: float, dt: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """libfranka's ``limitRate`` for torques: each joint's command clamped to within ``max_rate * dt`` of the
    previous command. Returns (limited command, which joints were clamped)."""
    if tau_prev is None:
        return tau, np.zeros(tau.shape, bool)
    step = max_rate * dt
    lo, hi = tau_prev - step, tau_prev + step
    return np.clip(tau, lo, hi), (tau < lo) | (tau > hi)


def pose_distance(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation rad) between two 4x4 poses."""
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), float(rotation_angle(A[:3, :3].T @ B[:3, :3]))


def interpolate(A: np.ndarray, B: np.ndarray, a: float) -> np.ndarray:
    """The pose ``a`` of the way from ``A`` to ``B`` (position linear, rotation along the geodesic)."""
    T = np.eye(4)
    T[:3, 3] = (1.0 - a) * A[:3, 3] + a * B[:3, 3]
    T[:3, :3] = A[:3, :3] @ so3_exp(a * so3_log(A[:3, :3].T @ B[:3, :3]))
    return T


class JumpLimiter:
    """The per-frame baseline's filter (:class:`pandaloop.config.JumpLimiterConfig`): :meth:`offer` an estimate,
    get whether it was accepted and the new target pose."""

    def __init__(self, cfg: JumpLimiterConfig):
        self.cfg = cfg
        self.target: np.ndarray | None = None
        self.t_accept = 0.0
        self._rejected: list[tuple[float, np.ndarray]] = []  # (arrival, estimate) rejected in a row

    def _within(self, A: np.ndarray, B: np.ndarray, age: float) -> bool:
        dt_, dr = pose_distance(A, B)
        c = self.cfg
        return dt_ <= c.max_jump_t + c.grow_t * age and dr <= math.radians(c.max_jump_deg + c.grow_deg * age)

    def offer(self, t: float, T_wo: np.ndarray) -> bool:
        """Take or reject the estimate ``T_wo`` arriving at ``t``; True when it changed the target."""
        c = self.cfg
        if self.target is None:
            self.target, self.t_accept = T_wo.copy(), t
            return True
        if self._within(self.target, T_wo, t - self.t_accept):
            self.target, self.t_accept = interpolate(self.target, T_wo, c.alpha), t
            self._rejected.clear()
            return True
        # rejected: but estimates that keep agreeing with each other (allowing the object's motion between
        # them) mean the object is there
        if self._rejected and not self._within(self._rejected[-1][1], T_wo, t - self._rejected[-1][0]):
            self._rejected.clear()
        self._rejected.append((t, T_wo.copy()))
        if len(self._rejected) >= c.reinit_after:
            self.target, self.t_accept = T_wo.copy(), t
            self._rejected.clear()
            return True
        return False


def select_index(valid: list[bool], score: list[float], n_meas: list[int], t_last: list[float],
                 mine: int | None, t: float = 0.0, stale_s: float = math.inf) -> int | None:
    """The reference track among one label's tracks (lists over them; ``mine``: the followed one's index or
    None): the followed one while it is valid; else the valid one with the highest score (the most confident);
    with none valid, the most recently measured confirmed track (two measurements or more) measured after the
    followed one (after an occlusion the estimates that started a new track are the newest evidence of where
    the object is, the followed track only its extrapolation; one unconfirmed estimate, often a flip, does not
    take over); else the followed one; else the newest track; else None. Sticking to a valid followed track
    keeps a second track of the label (e.g. of flipped estimates) from taking the robot over, except when the
    followed track has gone unmeasured for more than ``stale_s`` (at time ``t``) while a valid confirmed track of
    the label was measured since: the estimates now go to that one, and the followed one is only a stale
    average of where the object was."""
    n = len(valid)
    if mine is not None and valid[mine]:
        if t - t_last[mine] > stale_s:
            fresher = [i for i in range(n) if valid[i] and n_meas[i] >= 2 and t_last[i] > t_last[mine]]
            if fresher:
                return max(fresher, key=lambda i: (t_last[i], score[i]))
        return mine
    ok = [i for i in range(n) if valid[i]]
    if ok:
        return max(ok, key=lambda i: score[i])
    newer = [i for i in range(n) if n_meas[i] >= 2 and (mine is None or t_last[i] > t_last[mine])]
    if newer:
        return max(newer, key=lambda i: (t_last[i], score[i]))
    if mine is not None:
        return mine
    return max(range(n), key=lambda i: (t_last[i], score[i])) if n else None


@dataclass
class Chosen:
    """The reference track at one tick: its row in the cached prediction and what :func:`select_rows` uses."""

    row: int
    track_id: int
    valid: bool
    t_last: float
    T_wo: np.ndarray
    sigma_t: float


class TrackerReference:
    """The followed track's prediction at every control tick from a cached per-update table.

    :meth:`load` (once per tracker update) predicts every track of the label at the ticks ``t0 + k dt``,
    ``k < horizon``, with the tracker's own rule (``tracker.snapshot.predict_tracks``: the motion model's
    extrapolation, covariance growth, confidence and the hold through missed detections, vectorised over
    tracks x ticks); :meth:`at` (every tick) looks its row up and applies same-label suppression, which couples
    tracks at one instant, only where two tracks or more are confident at once. The result is the same as
    ``predict_tracks`` at each tick (``tests/pandaloop``)."""

    def __init__(self, config, radius: Mapping[int, float], dt: float, horizon: int, stale_s: float = math.inf):
        from tracker.motion_models import motion_model

        self.config, self.radius, self.dt, self.horizon = config, radius, float(dt), int(horizon)
        self.stale_s = float(stale_s)
        self.model = motion_model(config.motion)
        self.n = 0

    def load(self, snap, t0: float) -> None:
        """Predict the tracks of ``snap`` (a ``SnapshotBatch`` of one label) at ``t0 + k dt``, k < horizon."""
        from tracker.output import confidence_scores, ellipsoid_volumes, output_flags

        self.snap, self.t0 = snap, float(t0)
        n, m = len(snap), self.horizon
        self.n = n
        if n == 0:
            return
        cfg = self.config
        # the loop's own times t = k * dt (t0 is one of them), bit for bit
        k0 = int(round(self.t0 / self.dt))
        self.k0 = k0
        times = (k0 + np.arange(m)) * self.dt
        self.times = times
        dt = np.where(snap.has_score[:, None], 0.0, np.maximum(times[None, :] - snap.t[:, None], 0.0)).ravel()
        rep = lambda a: np.repeat(a, m, axis=0)  # noqa: E731  (track-major rows: track i's ticks together)
        T, cov, _ = self.model.extrapolate_batch(rep(snap.T_wo), rep(snap.cov),
                                                 {k: rep(v) for k, v in snap.motion.items()}, dt)
        vt, vr = ellipsoid_volumes(cov)
        score = np.where(rep(snap.has_score), rep(snap.score), confidence_scores(vt, vr, cfg.output.tau_t,
                                                                                  cfg.output.tau_r))
        if cfg.method == "passthrough":
            conf = rep(snap.has_score) | ((vt < cfg.output.tau_t) & (vr < cfg.output.tau_r))
        else:
            vt0, vr0 = ellipsoid_volumes(rep(snap.cov)) if cfg.output.hold_s > 0.0 else (None, None)
            conf, _ = output_flags(rep(snap.obj_id), T[:, :3, 3], vt, vr, score, cfg.output, None, vt0, vr0, dt,
                                   rep(snap.n_meas))
        self.T = T.reshape(n, m, 4, 4)
        self.sigma_t = np.sqrt(np.maximum(np.trace(cov[:, 3:, 3:], axis1=1, axis2=2), 0.0)).reshape(n, m)
        self.score = score.reshape(n, m)
        self.conf = conf.reshape(n, m)
        self.ids = snap.track_id.tolist()
        self.t_last = snap.t.tolist()  # a track's state is that of its last measurement
        self.n_meas = snap.n_meas.tolist()
        self.suppress = cfg.method != "passthrough" and cfg.output.suppress
        # validity (filled when a tick first needs its column) and scores per column, as lists: what a tick's
        # choice reads
        self.valid_cols: list[list[bool] | None] = [None] * m
        self.score_cols = self.score.T.tolist()

    def index(self, t: float) -> int:
        """Column of time ``t`` in the table; -1 when past its horizon (reload from the same snapshot)."""
        k = int(round(t / self.dt)) - self.k0
        return k if 0 <= k < self.horizon else -1

    def _valid(self, k: int) -> np.ndarray:
        """Validity of every track at column ``k``: confident minus same-label suppression."""
        conf = self.conf[:, k]
        if not self.suppress or int(conf.sum()) < 2:
            return conf  # one confident track or none: nothing to suppress
        from tracker.output import suppress

        cfg = self.config.output
        prefer = self.snap.n_meas if cfg.suppress_prefer == "measurements" else None
        return suppress(self.snap.obj_id, self.T[:, k, :3, 3], self.score[:, k], conf, self.radius,
                        cfg.suppress_radius_scale, prefer)

    def at(self, t: float, followed: int | None) -> Chosen | None:
        """The reference track at ``t`` (:func:`select_index`), from the table (reloaded from the same snapshot
        when ``t`` is past its horizon: no update for that long)."""
        if self.n == 0:
            return None
        k = self.index(t)
        if k < 0:
            self.load(self.snap, t)
            k = 0
        valid = self.valid_cols[k]
        if valid is None:
            valid = self.valid_cols[k] = self._valid(k).tolist()
        mine = self.ids.index(followed) if followed in self.ids else None
        i = select_index(valid, self.score_cols[k], self.n_meas, self.t_last, mine, t, self.stale_s)
        if i is None:
            return None
        return Chosen(i, self.ids[i], valid[i], self.t_last[i], self.T[i, k], float(self.sigma_t[i, k]))
