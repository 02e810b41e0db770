"""Tracker latency benchmark: per-update median / p99 with N tracked objects, predict cost per track, flatness.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_tracker.py [--frames 3000] [--objects 10]``. Prints a
Markdown table (times in ms, predict in microseconds per track). ``--output KEY=VALUE ...`` (e.g.
``hold_s=0.1 suppress_prefer=measurements``) adds, after each preset's row, a row of the same preset with those
``output`` options, in the same run (a same-run baseline); ``SECTION.KEY=VALUE`` sets another section's option
(e.g. ``association.established_min_meas=5``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from posecore.geometry import se3_exp
from tracker.config import load_preset
from tracker.covariance import measurement_cov
from tracker.tracker import Tracker
from tracker.types import Detection


def run(preset: str, n_obj: int, n_frames: int, seed: int = 0, output: dict | None = None) -> dict:
    rng = np.random.default_rng(seed)
    cfg = load_preset(preset)
    for key, value in (output or {}).items():
        section, _, name = key.rpartition(".")
        section = section or "output"
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **{name: value})})
    tr = Tracker(cfg, {1: 0.05})
    T0 = [se3_exp(np.r_[rng.normal(size=3), 0.25 * i - 1.2, 0.0, 1.0]) for i in range(n_obj)]
    tw = [np.r_[rng.normal(0, 0.2, 3), rng.normal(0, 0.05, 3)] for _ in range(n_obj)]
    upd = np.empty(n_frames)
    for k in range(n_frames):
        t = k / 30.0
        dets = []
        for T, w in zip(T0, tw, strict=True):
            T_true = T @ se3_exp(w * 2.0 * np.sin(0.5 * t))  # smooth, bounded back-and-forth motion
            xi = rng.multivariate_normal(np.zeros(6), measurement_cov(T_true, 40000.0, cfg.covariance))
            dets.append(Detection(1, T_true @ se3_exp(xi), 40000.0))
        a = time.perf_counter()
        tr.update(t, np.eye(4), dets)
        upd[k] = time.perf_counter() - a
    n_pred = 2000
    a = time.perf_counter()
    for i in range(n_pred):
        tr.predict(n_frames / 30.0 + i * 1e-3)
    pred_us = (time.perf_counter() - a) / n_pred / max(tr.n_tracks, 1) * 1e6
    blocks = [float(np.median(b)) * 1e3 for b in np.array_split(upd, 5)]
    label = preset + (" (" + ", ".join(f"{k}={v}" for k, v in output.items()) + ")" if output else "")
    return dict(preset=label, tracks=tr.n_tracks, median=float(np.median(upd)) * 1e3,
                p90=float(np.percentile(upd, 90)) * 1e3, p99=float(np.percentile(upd, 99)) * 1e3,
                predict_us=pred_us, blocks=blocks,
                created=tr.stats["tracks_created"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--presets", nargs="*", default=["const-velocity-recall", "const-pose-recall", "short-horizon"])
    ap.add_argument("--output", nargs="*", default=[], metavar="KEY=VALUE",
                    help="output options of an extra row per preset, e.g. hold_s=0.1 suppress_prefer=measurements")
    args = ap.parse_args()
    output = {}
    for item in args.output:
        key, _, value = item.partition("=")
        section, _, name = key.rpartition(".")
        default = getattr(getattr(load_preset(args.presets[0]), section or "output"), name)
        output[key] = type(default)(value)
    print(f"{args.objects} objects, {args.frames} frames at 30 fps, H = horizon of each preset\n")
    print("| preset | tracks | update median (ms) | update p99 (ms) | predict (us/track) | "
          "median per fifth of the stream (ms) |")
    print("|---|---|---|---|---|---|")
    variants = [None, output] if output else [None]
    for r in (run(p, args.objects, args.frames, output=o) for p in args.presets for o in variants):
        print(f"| {r['preset']} | {r['tracks']} | {r['median']:.2f} | {r['p99']:.2f} | {r['predict_us']:.1f} | "
              f"{' / '.join(f'{b:.2f}' for b in r['blocks'])} |")


if __name__ == "__main__":
    main()
