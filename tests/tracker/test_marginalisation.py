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


def _graph_size(tr: Tracker) -> tuple[int, int]:
    """The largest (variables, factors) held by any track's iSAM2 smoother."""
    sizes = [(g.isam.calculateEstimate().size(), g.isam.getFactorsUnsafe().nrFactors())
             for g in (t.graph for t in tr._tracks.values())]
    return tuple(max(s[i] for s in sizes) for i in range(2))


def stream(preset: str, n: int, n_obj: int = 2):
    rng = np.random.default_rng(0)
    tr = Tracker(load_preset(preset), RADIUS)
    poses = [pose((0.15 * i - 0.1, 0, 0.7)) for i in range(n_obj)]
    times, rss, sizes = [], [], []
    for k in range(n):
        dets = [det(1, noisy(P, 40000.0, rng)) for P in poses]
        a = time.perf_counter()
        tr.update(k / 30.0, np.eye(4), dets)
        times.append(time.perf_counter() - a)
        if k % 500 == 0:
            rss.append(_rss_mb())
            sizes.append(_graph_size(tr))
    assert tr.n_tracks == n_obj, tr.stats
    return np.array(times), np.array(rss), np.array(sizes), tr


def _check_flat_memory(rss, sizes, horizon: int, keys_per_state: int, grow_mb: float):
    """Memory: RSS flat, and every smoother bounded by its window (structural: what makes time flat too)."""
    assert rss[-1] - rss[1] < grow_mb, rss
    full = sizes[1]  # 500 frames in: the window is full
    assert full[0] == keys_per_state * horizon and full[1] <= 3 * keys_per_state * horizon, full
    assert (sizes[1:] <= full).all(), sizes


def _check_flat_time(times):
    q = len(times) // 5
    first, last = np.median(times[q:2 * q]), np.median(times[-q:])
    assert last < 1.5 * first + 1e-4, (first, last)


@pytest.mark.parametrize(("preset", "keys_per_state"), [("const-pose-recall", 1), ("const-velocity-recall", 2)])
def test_memory_and_graph_size_flat_over_a_long_stream(preset, keys_per_state):
    _, rss, sizes, tr = stream(preset, 2500)  # past one reseed (2000 states)
    _check_flat_memory(rss, sizes, tr.config.graph.horizon, keys_per_state, grow_mb=20.0)


@pytest.mark.perf
@pytest.mark.parametrize("preset", ["const-pose-recall", "const-velocity-recall"])
def test_update_time_flat_over_a_long_stream(preset):
    """Relative timing (late vs early updates): depends on the machine's load staying the same, so -m perf."""
    times, _, _, _ = stream(preset, 2500)
    _check_flat_time(times)


@pytest.mark.slow
def test_one_hour_stream_is_flat():
    times, rss, sizes, tr = stream("const-velocity-recall", 30 * 3600)
    _check_flat_memory(rss, sizes, tr.config.graph.horizon, 2, grow_mb=20.0)
    _check_flat_time(times)
