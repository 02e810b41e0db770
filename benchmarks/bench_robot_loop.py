"""The closed loop's cost per simulated second, tracker reference against ground-truth reference, alternated in
one process on the same scenario (the bundled ``panda_tracking``, videos off), so that the machine's load falls
on both alike. Reports the median process CPU and wall time per simulated second and the real-time factors
(simulated / elapsed), and their ratio tracker / ground truth.

Run: ``PYTHONPATH=. LP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_robot_loop.py [--rounds 3] [--duration 6]``
"""

from __future__ import annotations

import argparse
import os
import statistics

from pandaloop.config import load_run_config
from pandaloop.loop import build_scenario, run_variant


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=6.0, help="simulated seconds per run")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    cfg = load_run_config("panda_tracking", [f"duration={args.duration}", "video=false", f"seed={args.seed}"])
    sc = build_scenario(cfg)
    variants = ("ground_truth", "tracker")
    cpu: dict[str, list[float]] = {v: [] for v in variants}
    wall: dict[str, list[float]] = {v: [] for v in variants}
    run_variant(sc, "tracker")  # warm-up: imports, first renderer
    load0 = os.getloadavg()[0]
    for r in range(args.rounds):
        for v in variants if r % 2 == 0 else variants[::-1]:
            rec = run_variant(sc, v)
            cpu[v].append(rec.cpu_s / rec.sim_s)
            wall[v].append(rec.wall_s / rec.sim_s)
    med = {v: (statistics.median(cpu[v]), statistics.median(wall[v])) for v in variants}
    print(f"seed {args.seed}, {args.duration:g} s simulated per run, {args.rounds} rounds alternated, "
          f"{os.cpu_count()} cores, load average {load0:.1f} -> {os.getloadavg()[0]:.1f}\n")
    print("| reference | CPU s per simulated s | wall s per simulated s | real-time factor CPU / wall |")
    print("|---|---|---|---|")
    for v in variants:
        c, w = med[v]
        print(f"| {v} | {c:.3f} | {w:.3f} | {1 / c:.2f} / {1 / w:.2f} |")
    g, t = med["ground_truth"], med["tracker"]
    print(f"\ntracker / ground truth real-time factor: CPU {g[0] / t[0]:.3f}, wall {g[1] / t[1]:.3f}")


if __name__ == "__main__":
    main()
