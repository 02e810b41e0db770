"""RealtimeTracker's shared-memory hand-off: the cost of one ``publish`` (worker) and one ``read`` (caller, once
per new generation) of an N-track snapshot, without the tracker around them.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_handoff.py [--tracks 40] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from multiprocessing import shared_memory

import numpy as np

from tracker.config import load_preset
from tracker.realtime import _Layout, record_dtype
from tracker.snapshot import SnapshotBatch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", type=int, default=40, help="tracks in the snapshot")
    ap.add_argument("--capacity", type=int, default=500, help="records per buffer (max_tracks)")
    ap.add_argument("--calls", type=int, default=20000, help="calls per timed repeat")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats (the median is printed)")
    args = ap.parse_args()
    n = args.tracks
    motion = {"twist": np.zeros((n, 6)), "cov_twist": np.zeros((n, 6, 6))}  # the constant-velocity records
    batch = SnapshotBatch(np.arange(n), np.ones(n, np.int64), np.zeros(n), np.tile(np.eye(4), (n, 1, 1)),
                          np.zeros((n, 6, 6)), motion, np.zeros(n), np.zeros(n, bool), np.ones(n, np.int64))
    dtype = record_dtype(load_preset("const-velocity-recall"))
    shm = shared_memory.SharedMemory(create=True, size=_Layout.size(args.capacity, dtype))
    try:
        lay = _Layout(shm.buf, args.capacity, dtype, mp.get_context("spawn").Lock())
        lay.ctrl[:] = 0
        lay.publish(batch)
        timings = {"read": [], "publish": []}
        for _ in range(args.repeats):
            for name, call in (("read", lay.read), ("publish", lambda: lay.publish(batch))):
                a = time.perf_counter()
                for _ in range(args.calls):
                    call()
                timings[name].append((time.perf_counter() - a) / args.calls * 1e6)
        print(f"{n} tracks: read {np.median(timings['read']):.2f} us, publish {np.median(timings['publish']):.2f} us "
              f"(median of {args.repeats} x {args.calls} calls)")
        lay = None  # drop the views before unmapping
    finally:
        shm.close()
        shm.unlink()


if __name__ == "__main__":
    main()
