"""Real-time replay: ``update`` at the measurement rate in one thread, ``predict`` at 1 kHz in another.

Reports the latency distributions of both calls (seconds). By default the tracker is a
:class:`~tracker.realtime.RealtimeTracker` (GTSAM in a worker process, ``predict`` from shared memory):
``update`` is then the worker's time per frame (measured there), ``update call`` what the caller's ``update``
took (sending the frame) and ``publish`` the time from that call to the new snapshot being visible to
``predict``. ``in_process=True`` replays on a plain :class:`~tracker.tracker.Tracker` in this process, where
``predict`` waits for the GIL while ``update`` runs (GTSAM's C++ calls hold it), for comparison.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from tracker.config import TrackerConfig
from tracker.offline import Frame
from tracker.tracker import Tracker


@dataclass(frozen=True)
class LatencyStats:
    """Latency summary in seconds."""

    n: int
    median: float
    p99: float
    max: float

    @staticmethod
    def of(samples: Sequence[float]) -> LatencyStats:
        a = np.asarray(samples, dtype=np.float64)
        if a.size == 0:
            return LatencyStats(0, float("nan"), float("nan"), float("nan"))
        return LatencyStats(int(a.size), float(np.median(a)), float(np.percentile(a, 99)), float(a.max()))


@dataclass(frozen=True)
class ReplayReport:
    update: LatencyStats  # processing time per frame (in the worker for the realtime tracker)
    predict: LatencyStats
    predict_period: LatencyStats  # achieved time between predict calls
    frames: int
    duration_s: float
    update_call: LatencyStats | None = None  # caller's time in update() (realtime tracker only)
    publish: LatencyStats | None = None  # update() call to snapshot visible (realtime tracker only)
    dropped_updates: int = 0  # frames dropped because the worker was behind (realtime tracker only)
    in_process: bool = True


def replay(frames: Sequence[Frame], config: TrackerConfig, models_info, predict_hz: float = 1000.0,
           speed: float = 1.0, switch_interval_s: float | None = 1e-4, in_process: bool = False,
           progress: Callable[[int, int], None] | None = None) -> ReplayReport:
    """Replay ``frames`` (their ``t`` in seconds, divided by ``speed``) in real time on a fresh tracker: a
    :class:`~tracker.realtime.RealtimeTracker` (started before the clock starts), or with ``in_process`` a
    :class:`~tracker.tracker.Tracker`.

    ``switch_interval_s``: the interpreter's thread switch interval during the replay (Python's default 5 ms
    lets ``update`` hold the GIL for whole milliseconds); restored afterwards. None leaves it unchanged.
    ``progress(frames done, frames)`` is called after each update (outside the timed call).
    """
    if in_process:
        return _replay(Tracker(config, models_info), frames, predict_hz, speed, switch_interval_s, progress)
    from tracker.realtime import RealtimeTracker

    with RealtimeTracker(config, models_info) as tracker:
        return _replay(tracker, frames, predict_hz, speed, switch_interval_s, progress)


def _replay(tracker, frames, predict_hz, speed, switch_interval_s, progress=None) -> ReplayReport:
    realtime = not isinstance(tracker, Tracker)
    stop = threading.Event()
    pred_lat: list[float] = []
    pred_at: list[float] = []
    period = 1.0 / predict_hz
    t_start = time.perf_counter()
    t0_data = frames[0].t if frames else 0.0

    def predictor() -> None:
        nxt = time.perf_counter()
        while not stop.is_set():
            now = time.perf_counter()
            if now < nxt:
                time.sleep(max(0.0, nxt - now - 2e-4))
                while time.perf_counter() < nxt:
                    pass
            a = time.perf_counter()
            tracker.predict(t0_data + (a - t_start) * speed)
            b = time.perf_counter()
            pred_lat.append(b - a)
            pred_at.append(a)
            nxt += period
            if nxt < b:
                nxt = b

    old = sys.getswitchinterval()
    if switch_interval_s is not None:
        sys.setswitchinterval(switch_interval_s)
    upd_lat: list[float] = []
    th = threading.Thread(target=predictor, daemon=True)
    th.start()
    try:
        for k, fr in enumerate(frames):
            due = t_start + (fr.t - t0_data) / speed
            while True:
                now = time.perf_counter()
                if now >= due:
                    break
                time.sleep(min(due - now, 1e-3))
            a = time.perf_counter()
            tracker.update(fr.t, fr.T_wc, fr.detections)
            upd_lat.append(time.perf_counter() - a)
            if progress is not None:
                progress(k + 1, len(frames))
        if realtime:
            tracker.sync()  # the last frames, with predict still running
    finally:
        stop.set()
        th.join()
        sys.setswitchinterval(old)
    duration = time.perf_counter() - t_start
    periods = np.diff(pred_at) if len(pred_at) > 1 else []
    if not realtime:
        return ReplayReport(LatencyStats.of(upd_lat), LatencyStats.of(pred_lat), LatencyStats.of(periods),
                            len(frames), duration)
    lat = tracker.update_latencies()
    return ReplayReport(LatencyStats.of(lat[:, 0]), LatencyStats.of(pred_lat), LatencyStats.of(periods), len(frames),
                        duration, update_call=LatencyStats.of(upd_lat), publish=LatencyStats.of(lat[:, 1]),
                        dropped_updates=tracker.stats["dropped_updates_worker_behind"], in_process=False)
