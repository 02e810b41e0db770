"""Scoring a threshold sweep: the 243 output rules of one stored tracker run (``research.sweep.output_grid``), plus
the per-frame estimates, in one ``evaluate`` pass, as ``make experiments`` scores its tuning runs.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_sweep_scoring.py DATASET RUN.h5 PER_FRAME.csv
[--scenes 0,1,2] [--workers 1]`` (a run: ``tracker run DATASET --detections CSV --preset P --scenes 0 1 2 --out
RUN.csv`` writes RUN.h5 beside it). Prints the CPU seconds of the pass (``--workers 1``: all of it in this
process) and a digest of every file's counts and tallies in the order they were made and of its summary: two
trees on ``PYTHONPATH`` give the same scores when they print the same digest.
"""

from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np

from poseeval.scoring import EvalSettings, evaluate
from research.protocol import object_radii
from research.sweep import TrackOutputs, output_grid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("run", type=Path)
    ap.add_argument("per_frame", type=Path)
    ap.add_argument("--scenes", default="0,1,2")
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args()
    scenes = [int(s) for s in a.scenes.split(",")]
    outputs = TrackOutputs.from_h5(a.run).subset(scenes)
    radius = object_radii(a.dataset)
    items: list = [(f"t{tt:.3e}r{tr:.3e}n{n}", outputs.estimates(tt, tr, radius, min_meas=n))
                   for tt, tr, n in output_grid()]
    items.append(a.per_frame)
    settings = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=a.workers)
    cpu, wall = time.process_time(), time.perf_counter()
    results = evaluate(a.dataset, items, settings)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    h = hashlib.sha256()
    for r in results:
        h.update(repr((r.name, sorted(r.counts.items()))).encode())
        for key, t in r.tallies.items():
            h.update(repr((key, t.targets, t.submitted)).encode())
            for m, v in t.tp.items():
                h.update(m.encode() + np.asarray(v, dtype=np.int64).tobytes())
        h.update(repr(r.summary()).encode())
    print(f"{len(results)} files on scenes {scenes}: {cpu:.2f} s CPU in this process, {wall:.2f} s wall "
          f"({a.workers} worker(s)); scores digest {h.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
