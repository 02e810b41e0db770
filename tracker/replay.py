"""Real-time replay: ``update`` at the measurement rate in one thread, ``predict`` at 1 kHz in another.

Reports the latency distributions of both calls (seconds). ``predict`` never takes a lock; what it can wait for
is the GIL while ``update`` runs Python code (GTSAM's C++ calls hold it too), which is what this measures.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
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
    update: LatencyStats
    predict: LatencyStats
    predict_period: LatencyStats  # achieved time between predict calls
    frames: int
    duration_s: float


def replay(frames: Sequence[Frame], config: TrackerConfig, models_info, predict_hz: float = 1000.0,
           speed: float = 1.0, switch_interval_s: float | None = 1e-4) -> ReplayReport:
    """Replay ``frames`` (their ``t`` in seconds, divided by ``speed``) in real time on a fresh tracker.

    ``switch_interval_s``: the interpreter's thread switch interval during the replay (Python's default 5 ms
    lets ``update`` hold the GIL for whole milliseconds); restored afterwards. None leaves it unchanged.
    """
    tracker = Tracker(config, models_info)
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
        for fr in frames:
            due = t_start + (fr.t - t0_data) / speed
            while True:
                now = time.perf_counter()
                if now >= due:
                    break
                time.sleep(min(due - now, 1e-3))
            a = time.perf_counter()
            tracker.update(fr.t, fr.T_wc, fr.detections)
            upd_lat.append(time.perf_counter() - a)
    finally:
        stop.set()
        th.join()
        sys.setswitchinterval(old)
    periods = np.diff(pred_at) if len(pred_at) > 1 else []
    return ReplayReport(LatencyStats.of(upd_lat), LatencyStats.of(pred_lat), LatencyStats.of(periods), len(frames),
                        time.perf_counter() - t_start)
