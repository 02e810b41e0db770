"""Where the controller's object reference comes from: one strategy per variant behind one interface.

A strategy sees what the loop sees: each estimate when it arrives (:meth:`ReferenceStrategy.estimate`, with the
image's measured camera pose and the target's best detection in the world) and each control tick
(:meth:`ReferenceStrategy.tick`). It keeps the reference ``T_wo`` the controller is given, whether it is
``valid`` and whether it was ever ``initialised``. A new strategy is one class here and one line in
:data:`STRATEGIES` (the config's variant names come from it)."""

from __future__ import annotations

import time

import numpy as np

from pandaloop.reference import Blend, JumpLimiter, TrackerReference

TRACKER_UPDATE_S = 0.01  # simulated time the tracker's update may take before its state is used: 10 ms, the
# p99 of RealtimeTracker's update (BENCHMARKS.md); the loop sends the update when an estimate arrives, runs the
# physics on, and takes the worker's snapshot at this fixed delay, so that runs stay deterministic while the
# worker computes on the other core (waiting at once for it cost the 1 kHz loop the worker's whole update)


class ReferenceStrategy:
    """The reference of one variant. ``T_wo`` starts at the object's start pose (the robot holds it until a
    reference arrives); ``valid`` / ``initialised`` feed the record's "no valid reference" reasons."""

    def __init__(self, sc, T_start: np.ndarray, dt: float) -> None:
        self.sc, self.dt = sc, float(dt)
        self.T_wo = T_start
        self.valid = False
        self.initialised = False

    def estimate(self, t: float, T_wc_img: np.ndarray, detections: list, target: np.ndarray | None,
                 t_image: float) -> float:
        """An estimate arrives at ``t`` (``target``: the target's best detection in the world, or None);
        returns when it reaches the reference."""
        return t

    def tick(self, t: float, T_gt: np.ndarray, row: dict) -> None:
        """Control tick at ``t`` (``T_gt``: the true object pose); extra per-tick fields go into ``row``."""

    def overlay(self) -> np.ndarray | None:
        """The pose drawn as the reference outline in the hand camera video (None: none)."""
        return None

    def close(self) -> dict:
        """Release what the strategy holds; what it reports in the record."""
        return {}


class GroundTruth(ReferenceStrategy):
    """The object's true pose (the ideal reference)."""

    def __init__(self, sc, T_start: np.ndarray, dt: float) -> None:
        super().__init__(sc, T_start, dt)
        self.valid = self.initialised = True

    def tick(self, t: float, T_gt: np.ndarray, row: dict) -> None:
        self.T_wo = T_gt


class PerFrame(ReferenceStrategy):
    """The newest estimate of the target label (highest score in its image), held until the next."""

    def estimate(self, t, T_wc_img, detections, target, t_image):
        if target is not None:
            self.T_wo = target
            self.initialised = True
        self.valid = target is not None
        return t


class PerFrameLimited(ReferenceStrategy):
    """What a user would write without a tracker: the estimates through a jump limiter and a low-pass
    (:class:`pandaloop.reference.JumpLimiter`), each new target reached by a smooth blend."""

    def __init__(self, sc, T_start: np.ndarray, dt: float) -> None:
        super().__init__(sc, T_start, dt)
        self.limiter = JumpLimiter(sc.cfg.limiter)
        self.blend = Blend(sc.cfg.limiter.blend_s)
        self.T_target = T_start

    def estimate(self, t, T_wc_img, detections, target, t_image):
        if target is None:
            self.valid = False
            return t
        accepted = self.limiter.offer(t, target)
        if accepted:
            self.T_target = self.limiter.target
            self.blend.start(t, self.T_wo, self.T_target)  # from the start pose too: no step
            self.initialised = True
        self.valid = accepted
        return t

    def tick(self, t, T_gt, row):
        self.T_wo = self.blend.apply(t, self.T_target)

    def overlay(self):
        return self.T_wo if self.initialised else None


class TrackerFollow(ReferenceStrategy):
    """The tracker's prediction every tick: updated with each estimate (its image's time and camera pose), in
    this process when its state is taken ``TRACKER_UPDATE_S`` after the arrival (``tracker_process: inline``)
    or by a ``RealtimeTracker`` worker (``worker``): the same states. The target label's tracks are tabulated
    once per update (:class:`pandaloop.reference.TrackerReference`); the followed track is chosen by
    :func:`pandaloop.reference.select_index`, extrapolated while its predicted position uncertainty stays under
    ``tracker_hold_sigma_t`` (then held), and each update's correction (or a switch of track) is reached by a
    smooth blend (``reference_blend_s``)."""

    def __init__(self, sc, T_start: np.ndarray, dt: float) -> None:
        from tracker.config import load_config

        super().__init__(sc, T_start, dt)
        cfg = sc.cfg
        tcfg = load_config(preset=cfg.tracker_preset, overrides=list(cfg.tracker_set))
        self.worker = cfg.tracker_process == "worker"
        if self.worker:
            from tracker.realtime import RealtimeTracker

            self.tracker = RealtimeTracker(tcfg, sc.infos)
        else:
            from tracker.tracker import Tracker

            self.tracker = Tracker(tcfg, sc.infos)
        radius = {int(k): float(v.bounding_sphere_radius) for k, v in sc.infos.items()}
        # one table per update, long enough for the next one (a missed one reloads the table)
        period = 1.0 / cfg.estimator.rate_hz
        self.table = TrackerReference(self.tracker.config, radius, dt, int(round(1.5 * period / dt)) + 1,
                                      cfg.tracker_switch_stale_s)
        self.blend = Blend(cfg.reference_blend_s)
        self.inline: list[tuple] = []  # inline: the updates to make when the worker's state would be taken
        self.sync_at: float | None = None  # when the state of the newest update is taken
        self.held: tuple | None = None  # ((track id, its last measurement time), the pose held from there on)
        self.followed: int | None = None
        self.have_track = False
        self.ref_s = 0.0  # wall time of the reference per tick (the followed track's prediction)
        self.waits: list[float] = []  # wall time spent on (inline) or waiting for (worker) each update

    def estimate(self, t, T_wc_img, detections, target, t_image):
        from tracker.types import Detection

        update = (t_image, T_wc_img, [Detection(d.obj_id, d.T_co, d.n_px, d.score) for d in detections])
        if self.worker:
            self.tracker.update(*update)
        else:
            self.inline.append(update)
        self.sync_at = t + TRACKER_UPDATE_S
        return self.sync_at

    def _take_state(self, t: float) -> None:
        """The worker had TRACKER_UPDATE_S of simulated time (physics ran meanwhile): take its state; a sync
        round trip only when it is not done (each costs a wake-up of both processes)."""
        w1 = time.perf_counter()
        if self.inline:  # the same updates, made here: the same state as the worker's
            for update in self.inline:
                self.tracker.update(*update)
            self.inline.clear()
        elif self.worker and self.tracker.pending:  # the update is still running
            self.tracker.sync()
        self.waits.append(time.perf_counter() - w1)
        # the target label's tracks only: suppression is per label, so their prediction is the same as from
        # all tracks; predicted once for every tick up to the next update
        snap = self.tracker.snapshot()
        self.table.load(snap.subset(snap.obj_id == self.sc.target_id), t)
        self.sync_at = None

    def tick(self, t, T_gt, row):
        cfg = self.sc.cfg
        w0 = time.perf_counter()
        synced = self.sync_at is not None and t >= self.sync_at - 1e-9
        if synced:
            self._take_state(t)
        best = self.table.at(t, self.followed)
        self.valid = best is not None and best.valid
        self.have_track = best is not None
        if best is not None:
            if best.track_id != self.followed:
                synced = True  # a switch of track is blended like an update
            self.followed = best.track_id
            T_new = best.T_wo
            key = (best.track_id, best.t_last)
            if self.held is not None and self.held[0] == key:
                T_new = self.held[1]
            elif best.sigma_t > cfg.tracker_hold_sigma_t or t - best.t_last > cfg.tracker_max_extrapolation_s:
                # the motion model is no longer to be trusted: hold where it stopped being
                self.held = (key, T_new)
            if synced:
                self.blend.start(t, self.T_wo, T_new)
            self.T_wo = self.blend.apply(t, T_new)
            self.initialised = True
            row["held"] = float(self.held is not None and self.held[0] == key)
            row["track_sigma_t"] = best.sigma_t
            row["track_id"] = best.track_id
        self.ref_s += time.perf_counter() - w0

    def overlay(self):
        return self.T_wo if self.have_track else None

    def close(self) -> dict:
        if self.worker:
            self.tracker.sync()  # the worker's counters (the loop only syncs when an update is late)
        out = {"stats": dict(self.tracker.stats), "reference_s": self.ref_s - sum(self.waits),
               "sync_waits_s": self.waits}
        if self.worker:
            self.tracker.close()
        return out


# variant name -> strategy (pandaloop.config's variant names are these keys)
STRATEGIES: dict[str, type[ReferenceStrategy]] = {
    "per_frame": PerFrame,
    "per_frame_limited": PerFrameLimited,
    "tracker": TrackerFollow,
    "ground_truth": GroundTruth,
}
