"""Re-thresholding a stored tracker run over the sweep's grid of output rules: the harness's all-frames-at-once
``TrackOutputs.estimates`` against the output rule applied frame by frame (the definition it must equal).

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_rethreshold.py DATASET RUN.h5 [RUN.h5 ...] [--scenes 0,1,2]``
(the runs: ``DATA/experiments/<estimator>/<dataset>/runs/tune/*.h5`` of ``make experiments``). Prints, per run,
the seconds for all 243 rules each way (same process, alternated, the best of ``--repeats``) and stops with an
error unless both give the same estimates in the same order, to the last bit.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from posebop.results import Estimate
from research.protocol import object_radii
from research.sweep import TrackOutputs, output_grid
from tracker.config import OutputConfig
from tracker.output import confidence_scores, output_flags


def frame_by_frame(outputs: TrackOutputs, tau_t: float, tau_r: float, radius: dict[int, float],
                   min_meas: int) -> list[Estimate]:
    """The tracker's output rule on each stored frame in turn."""
    rule = OutputConfig(tau_t=tau_t, tau_r=tau_r, min_meas=min_meas)
    out = []
    for (sid, im), (T_co, obj, pos, vt, vr, n) in outputs.frames.items():
        scores = confidence_scores(vt, vr, tau_t, tau_r)
        _, keep = output_flags(obj, pos, vt, vr, scores, rule, radius, n_meas=n)
        out += [Estimate(sid, im, int(obj[i]), float(scores[i]), T_co[i], -1.0) for i in np.nonzero(keep)[0]]
    return out


def same(a: list[Estimate], b: list[Estimate]) -> bool:
    return len(a) == len(b) and all(
        (x.scene_id, x.im_id, x.obj_id, x.score, x.time) == (y.scene_id, y.im_id, y.obj_id, y.score, y.time)
        and np.array_equal(x.T_co, y.T_co) for x, y in zip(a, b, strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--scenes", default="0,1,2", help="the sweep's scenes (the tuning scenes)")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    radius = object_radii(args.dataset)
    scenes = {int(s) for s in args.scenes.split(",")}
    grid = output_grid()
    print("| run | states | rules | frame by frame (s) | all frames at once (s) | ratio |")
    print("|---|---|---|---|---|---|")
    for run in args.runs:
        outputs = TrackOutputs.from_h5(run).subset(scenes)
        ref_s, new_s = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            ref = [frame_by_frame(outputs, tt, tr, radius, n) for tt, tr, n in grid]
            t1 = time.perf_counter()
            new = [outputs.estimates(tt, tr, radius, min_meas=n) for tt, tr, n in grid]
            t2 = time.perf_counter()
            ref_s.append(t1 - t0)
            new_s.append(t2 - t1)
        if not all(same(a, b) for a, b in zip(ref, new, strict=True)):
            raise SystemExit(f"{run}: the estimates differ")
        states = sum(len(v[1]) for v in outputs.frames.values())
        print(f"| {run.name} | {states} | {len(grid)} | {min(ref_s):.2f} | {min(new_s):.2f} | "
              f"{min(ref_s) / min(new_s):.1f}x |")


if __name__ == "__main__":
    main()
