"""The hand-written fixed-lag smoother (tracker/graph.py) against GTSAM's Incremental- and BatchFixedLagSmoother.

Two parts, each backend swapped into the unchanged ``Tracker`` (see gtsam_fixed_lag.py):

* latency: bench_tracker's stream (10 objects, 30 fps), per-update median and p90, the backends interleaved
  over ``--rounds`` rounds (order rotated each round) so that load from other jobs hits all of them alike;
* accuracy: ``tracker.offline.run_dataset`` on a dataset's scenes with one preset, then ``tracker eval`` on the
  results files (one comparison table), plus the per-update latency on those real frames.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_smoother.py --dataset data/SynthHOPEDynamic
--detections data/measurements/cosypose_SynthHOPEDynamic-test.csv --scenes 3,4,5,6,7,8,9 --out /tmp/smoother``.
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmark modules

import bench_tracker  # noqa: E402
from gtsam_fixed_lag import GtsamFixedLagGraph  # noqa: E402

import tracker.tracker as tracker_module  # noqa: E402
from tracker.config import load_preset  # noqa: E402
from tracker.graph import make_graph  # noqa: E402
from tracker.offline import run_dataset  # noqa: E402

BACKENDS = {
    "hand-written": make_graph,
    "gtsam-incremental": lambda cfg, t, T_wo, cov, phase=0: GtsamFixedLagGraph(cfg, t, T_wo, cov, phase),
    "gtsam-batch": lambda cfg, t, T_wo, cov, phase=0: GtsamFixedLagGraph(cfg, t, T_wo, cov, phase, batch=True),
}


@contextlib.contextmanager
def backend(name: str) -> Iterator[None]:
    """Make ``Tracker`` build its track graphs with backend ``name`` (benchmark only: the tracker has one)."""
    saved = tracker_module.make_graph
    tracker_module.make_graph = BACKENDS[name]
    try:
        yield
    finally:
        tracker_module.make_graph = saved


def latency(names: list[str], preset: str, objects: int, frames: int, rounds: int) -> None:
    runs: dict[str, list[dict]] = {n: [] for n in names}
    for r in range(rounds):
        for i in range(len(names)):
            name = names[(i + r) % len(names)]
            with backend(name):
                runs[name].append(bench_tracker.run(preset, objects, frames))
    base = float(np.median([x["median"] for x in runs[names[0]]]))
    print(f"\n{objects} objects, {frames} frames at 30 fps, preset {preset}, {rounds} interleaved rounds\n")
    print("| backend | tracks | update median (ms), per round | median of rounds | p90 of rounds | ratio |")
    print("|---|---|---|---|---|---|")
    for name in names:
        med = [x["median"] for x in runs[name]]
        p90 = float(np.median([x["p90"] for x in runs[name]]))
        print(f"| {name} | {runs[name][0]['tracks']} | {' / '.join(f'{m:.2f}' for m in med)} | "
              f"{np.median(med):.2f} | {p90:.2f} | {np.median(med) / base:.2f} |")


def accuracy(names: list[str], preset: str, dataset: Path, detections: Path, scenes: list[int], out: Path,
             workers: int) -> None:
    cfg = load_preset(preset)
    out.mkdir(parents=True, exist_ok=True)
    csvs = []
    print(f"\n{dataset.name} scenes {scenes}, preset {preset}: per-update latency on the real frames\n")
    print("| backend | frames | update median (ms) | update p90 (ms) | estimates out |")
    print("|---|---|---|---|---|")
    for name in names:
        csv = out / f"{name}_{preset}.csv"
        with backend(name):
            s = run_dataset(dataset, detections, cfg, csv, scene_ids=scenes)
        t = np.asarray(s.update_times) * 1e3
        print(f"| {name} | {s.frames} | {np.median(t):.2f} | {np.percentile(t, 90):.2f} | {s.estimates_out} |",
              flush=True)
        csvs.append(str(csv))
    cmd = [sys.executable, "-m", "tracker", "eval", str(dataset), *csvs, "--scenes", ",".join(map(str, scenes)),
           "--workers", str(workers), "--out", str(out / "eval.json")]
    print("\n$ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backends", default=",".join(BACKENDS), help="comma-separated, the first is the baseline")
    ap.add_argument("--preset", default="const-velocity-recall", help="tracker preset for both parts")
    ap.add_argument("--frames", type=int, default=1000, help="frames of the latency stream")
    ap.add_argument("--objects", type=int, default=10, help="objects in the latency stream")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved latency rounds (0: skip the latency part)")
    ap.add_argument("--dataset", type=Path, help="BOP dataset for the accuracy part (omit to skip it)")
    ap.add_argument("--detections", type=Path, help="per-frame estimates CSV for the accuracy part")
    ap.add_argument("--scenes", default="3,4,5,6,7,8,9", help="comma-separated scene ids to track and score")
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_smoother"), help="folder for results files")
    ap.add_argument("--workers", type=int, default=2, help="evaluation worker processes")
    args = ap.parse_args()
    names = [n.strip() for n in args.backends.split(",") if n.strip()]
    unknown = [n for n in names if n not in BACKENDS]
    if unknown:
        ap.error(f"--backends: unknown {', '.join(unknown)} (known: {', '.join(BACKENDS)})")
    if args.rounds > 0:
        latency(names, args.preset, args.objects, args.frames, args.rounds)
    if args.dataset is not None:
        if args.detections is None:
            ap.error("--dataset needs --detections")
        scenes = [int(s) for s in args.scenes.split(",")]
        accuracy(names, args.preset, args.dataset, args.detections, scenes, args.out, args.workers)


if __name__ == "__main__":
    main()
