"""Fixed-lag smoothing keeps per-update time and memory flat over long streams."""

import time

import numpy as np
import pytest

from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import load_preset
from tracker.tracker import Tracker


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 1e6


def stream(preset: str, n: int, n_obj: int = 2):
    rng = np.random.default_rng(0)
    tr = Tracker(load_preset(preset), RADIUS)
    poses = [pose((0.15 * i - 0.1, 0, 0.7)) for i in range(n_obj)]
    times, rss = [], []
    for k in range(n):
        dets = [det(1, noisy(P, 40000.0, rng)) for P in poses]
        a = time.perf_counter()
        tr.update(k / 30.0, np.eye(4), dets)
        times.append(time.perf_counter() - a)
        if k % 500 == 0:
            rss.append(_rss_mb())
    assert tr.n_tracks == n_obj, tr.stats
    return np.array(times), np.array(rss), tr


def _check_flat(times, rss, grow_mb):
    q = len(times) // 5
    first, last = np.median(times[q:2 * q]), np.median(times[-q:])
    assert last < 1.5 * first + 1e-4, (first, last)
    assert rss[-1] - rss[1] < grow_mb, rss


@pytest.mark.parametrize("preset", ["const-pose-recall", "const-velocity-recall"])
def test_update_time_and_memory_flat_over_a_long_stream(preset):
    times, rss, tr = stream(preset, 2500)  # past one reseed (2000 states)
    _check_flat(times, rss, grow_mb=20.0)


@pytest.mark.slow
def test_one_hour_stream_is_flat():
    times, rss, _ = stream("const-velocity-recall", 30 * 3600)
    _check_flat(times, rss, grow_mb=20.0)
