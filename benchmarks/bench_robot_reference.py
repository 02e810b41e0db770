"""The tracker reference's cost per 1 kHz control tick: the per-tick ``predict_tracks`` + ``select_track`` of
the target label's tracks (what the closed loop did every tick) against ``robot.reference.TrackerReference``
(the label's prediction tabulated once per 5 Hz update, looked up every tick), on the same snapshots, in the
same process.

Run: ``PYTHONPATH=. LP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_robot_reference.py`` (prints a markdown
table: tracks of the label in the snapshot, microseconds per tick, median of 5 repetitions of 2000 ticks with
an update every 200 ticks; the table's cost includes its loads). The snapshots come from the in-process tracker
fed a box moving at 5 cm/s at 5 Hz, plus flipped estimates (a second track of the label) and, for the largest
case, more tracks of the label from offset estimates.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pandaloop.loop import select_track
from pandaloop.reference import TrackerReference
from tracker.config import load_config
from tracker.snapshot import predict_tracks
from tracker.tracker import Tracker
from tracker.types import Detection

LABEL = 12
OVERRIDES = ["output.tau_t=3e-4", "output.tau_r=0.02", "tracks.max_unseen_s=2.5"]  # pandaloop/config.py's default


def snapshot(n_extra: int, seed: int = 0):
    """A snapshot of label LABEL: one moving box track plus ``n_extra`` other tracks of the label."""
    from posebop.models import read_models_info
    from poserender.library import default_models_dir

    infos = read_models_info(default_models_dir() / "models_info.json")
    cfg = load_config(preset="authors-const-velocity-recall", overrides=OVERRIDES)
    trk = Tracker(cfg, infos)
    rng = np.random.default_rng(seed)
    for i in range(10):
        T_co = np.eye(4)
        T_co[:3, 3] = [0.01 * i + rng.normal(0, 0.002), 0.0, 0.4]
        dets = [Detection(LABEL, T_co, 2000, 0.9)]
        for j in range(n_extra):  # offset / flipped estimates: further tracks of the label
            F = T_co.copy()
            F[:3, :3] = np.diag([1.0, -1.0, -1.0]) if j % 2 == 0 else np.diag([-1.0, -1.0, 1.0])
            F[1, 3] += 0.3 * (j + 1)
            dets.append(Detection(LABEL, F, 2000, 0.8))
        trk.update(0.2 * i, np.eye(4), dets)
    snap = trk.snapshot()
    radius = {int(k): float(v.bounding_sphere_radius) for k, v in infos.items()}
    return snap.subset(snap.obj_id == LABEL), cfg, radius


def per_tick(snap, cfg, radius, ticks: int, every: int, t0: float) -> float:
    followed = None
    w = time.perf_counter()
    for k in range(ticks):
        t = t0 + k * 1e-3
        best = select_track(predict_tracks(snap, t, cfg, radius), LABEL, followed, t)
        followed = best.track_id
    return (time.perf_counter() - w) / ticks * 1e6


def tabulated(snap, cfg, radius, ticks: int, every: int, t0: float) -> float:
    table = TrackerReference(cfg, radius, 1e-3, int(1.5 * every) + 1)
    k0 = int(round(t0 / 1e-3))
    followed = None
    w = time.perf_counter()
    for k in range(ticks):
        t = (k0 + k) * 1e-3
        if k % every == 0:
            table.load(snap, t)
        followed = table.at(t, followed).track_id
    return (time.perf_counter() - w) / ticks * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print("| tracks of the label | per-tick predict_tracks + select_track (us/tick) | tabulated per update "
          "(us/tick) | speed-up |\n|---|---|---|---|")
    for extra in (0, 1, 4):
        snap, cfg, radius = snapshot(extra)
        a = float(np.median([per_tick(snap, cfg, radius, args.ticks, 200, 2.0) for _ in range(args.repeat)]))
        b = float(np.median([tabulated(snap, cfg, radius, args.ticks, 200, 2.0) for _ in range(args.repeat)]))
        print(f"| {len(snap)} | {a:.1f} | {b:.1f} | {a / b:.1f}x |", flush=True)


if __name__ == "__main__":
    main()
