"""Same-run A/B of the tracker update: this tree against another source tree, alternated, with an output digest.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_tracker_ab.py --baseline DIR [--rounds 3] [--frames 600]
[--presets const-velocity-recall const-pose-recall]``. ``DIR``: a checkout of the code to compare against (e.g.
``git archive COMMIT | tar -x -C DIR``). The stream is bench_tracker.py's (10 objects of one label, the paper's
noise at 40k px, 30 fps), generated once and replayed by a fresh process per tree and round, the two trees
alternated (A B, then B A, ...) so that the machine's load falls on both. Per update: thread CPU time
(``time.thread_time``, less sensitive to other processes than wall time) and wall time.

Digest: SHA-256 over every published snapshot (ids, times, poses, covariances, motion fields, measurement counts)
after every update, and over every ``predict`` 10 ms later (poses, covariances, volumes, flags, scores); equal
digests mean the two trees gave the same outputs to the last bit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def make_stream(preset: str, n_obj: int, n_frames: int, seed: int = 0) -> dict[str, np.ndarray]:
    """bench_tracker.py's stream: (frames, n_obj, 4, 4) measured T_co and the frame times."""
    from posecore.geometry import se3_exp
    from tracker.config import load_preset
    from tracker.covariance import measurement_cov

    rng = np.random.default_rng(seed)
    cfg = load_preset(preset)
    T0 = [se3_exp(np.r_[rng.normal(size=3), 0.25 * i - 1.2, 0.0, 1.0]) for i in range(n_obj)]
    tw = [np.r_[rng.normal(0, 0.2, 3), rng.normal(0, 0.05, 3)] for _ in range(n_obj)]
    T_co = np.empty((n_frames, n_obj, 4, 4))
    for k in range(n_frames):
        t = k / 30.0
        for i, (T, w) in enumerate(zip(T0, tw, strict=True)):
            T_true = T @ se3_exp(w * 2.0 * np.sin(0.5 * t))
            xi = rng.multivariate_normal(np.zeros(6), measurement_cov(T_true, 40000.0, cfg.covariance))
            T_co[k, i] = T_true @ se3_exp(xi)
    return {"T_co": T_co, "t": np.arange(n_frames) / 30.0}


def _digest_batch(h, b) -> None:
    for a in (b.track_id, b.obj_id, b.t, b.T_wo, b.cov, b.n_meas):
        h.update(np.ascontiguousarray(a).tobytes())
    for k in sorted(b.motion):
        h.update(k.encode())
        h.update(np.ascontiguousarray(b.motion[k]).tobytes())


def replay(preset: str, stream_path: str) -> dict:
    """Replay the stream through a Tracker of the tree on ``sys.path``; timings and digest."""
    from tracker.config import load_preset
    from tracker.tracker import Tracker
    from tracker.types import Detection

    data = np.load(stream_path)
    T_co, times = data["T_co"], data["t"].tolist()
    frames = [[Detection(1, T, 40000.0) for T in T_co[k]] for k in range(len(times))]
    tr = Tracker(load_preset(preset), {1: 0.05})
    h = hashlib.sha256()
    cpu = np.empty(len(times))
    wall = np.empty(len(times))
    eye = np.eye(4)
    for k, (t, dets) in enumerate(zip(times, frames, strict=True)):
        w0 = time.perf_counter()
        c0 = time.thread_time()
        tr.update(t, eye, dets)
        cpu[k] = time.thread_time() - c0
        wall[k] = time.perf_counter() - w0
        _digest_batch(h, tr.snapshot())
        for s in tr.predict(t + 0.01):
            h.update(np.ascontiguousarray(s.T_wo).tobytes())
            h.update(np.ascontiguousarray(s.cov).tobytes())
            h.update(repr((s.track_id, s.vol_t, s.vol_r, s.confident, s.valid, s.score, s.n_meas)).encode())
    return dict(cpu_median=float(np.median(cpu)) * 1e3, cpu_p99=float(np.percentile(cpu, 99)) * 1e3,
                wall_median=float(np.median(wall)) * 1e3, wall_p99=float(np.percentile(wall, 99)) * 1e3,
                tracks=tr.n_tracks, digest=h.hexdigest())


def _run_tree(tree: Path, preset: str, stream_path: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--replay", preset, stream_path],
                         env=env, cwd=str(tree), check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", type=Path, help="source tree to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--presets", nargs="*", default=["const-velocity-recall", "const-pose-recall"])
    ap.add_argument("--replay", nargs=2, metavar=("PRESET", "STREAM"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.replay:
        print(json.dumps(replay(*args.replay)))
        return
    if args.baseline is None:
        ap.error("--baseline DIR is required")
    trees = {"baseline": args.baseline.resolve(), "this tree": ROOT}
    print(f"{args.objects} objects, {args.frames} frames at 30 fps, {args.rounds} rounds, alternated; "
          "update thread CPU (ms)\n")
    print("| preset | tree | tracks | CPU median per round | median of rounds | CPU p99 (median) | "
          "wall median (median) | digest |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            stream_path = str(Path(tmp) / f"{preset}.npz")
            np.savez(stream_path, **make_stream(preset, args.objects, args.frames))
            res: dict[str, list[dict]] = {name: [] for name in trees}
            for r in range(args.rounds):
                order = list(trees) if r % 2 == 0 else list(trees)[::-1]
                for name in order:
                    res[name].append(_run_tree(trees[name], preset, stream_path))
            for name, rows in res.items():
                meds = [x["cpu_median"] for x in rows]
                digests = {x["digest"][:12] for x in rows}
                print(f"| {preset} | {name} | {rows[0]['tracks']} | {' / '.join(f'{m:.2f}' for m in meds)} | "
                      f"{np.median(meds):.2f} | {np.median([x['cpu_p99'] for x in rows]):.2f} | "
                      f"{np.median([x['wall_median'] for x in rows]):.2f} | {', '.join(sorted(digests))} |")
            ratio = np.median([x["cpu_median"] for x in res["this tree"]]) / np.median(
                [x["cpu_median"] for x in res["baseline"]])
            same = {x["digest"] for x in res["baseline"]} == {x["digest"] for x in res["this tree"]}
            print(f"| {preset} | ratio this / baseline | | | {ratio:.2f} | | | "
                  f"{'identical' if same else 'DIFFERENT'} |")


if __name__ == "__main__":
    main()
