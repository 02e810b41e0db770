"""DMP object paths: acceleration kick at the waypoints and generation time.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/bench_dmp_paths.py [--seeds 10] [--segments 3]``. For each
setting (1 s and 200/30 s segments; the paper's weights: +-500 x position_scale 0.25, rotation_scale 1.0;
uniformly random waypoint orientations in the authors' box [-0.25, 0.25]^2 x [0.3, 0.8] m; waypoint speeds up to
0.03 m/s and 0.1 rad/s) it prints, pooled over the seeds, the frame-to-frame velocity change at the waypoint
frames (30 fps finite differences, linear and angular) over its mid-segment median
(``synth.motion.object_paths.waypoint_velocity_changes``): median and max over the waypoints, and the peak change
from the first waypoint on over that median; then the median CPU time of ``dmp_object_trajectory`` for 351 frames.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from synth.config import DmpConfig
from synth.motion.object_paths import dmp_object_path, dmp_object_trajectory, waypoint_velocity_changes

WORKSPACE = np.array([[-0.25, -0.25, 0.3], [0.25, 0.25, 0.8]])
FPS = 30.0


def measure(cfg: DmpConfig, seeds: int, segments: int) -> dict[str, float]:
    pooled: dict[str, list[np.ndarray]] = {}
    peak = {"linear": [], "angular": []}
    for seed in range(seeds):
        path = dmp_object_path(np.random.default_rng(seed), segments * cfg.segment_s, WORKSPACE, cfg)
        ch = waypoint_velocity_changes(path, FPS)
        for key, val in ch.items():
            pooled.setdefault(key, []).append(val)
        later = ch["t"] > path.waypoint_times[1] - 1.5 / FPS  # the first segment's start has no junction
        for kind in peak:
            peak[kind].append(ch[kind][later].max())
    out = {}
    for kind in ("linear", "angular"):
        mid = np.median(np.concatenate(pooled[f"{kind}_mid"]))
        wp = np.concatenate(pooled[f"{kind}_waypoint"])
        out[f"{kind}_median"] = float(np.median(wp) / mid)
        out[f"{kind}_max"] = float(np.max(wp) / mid)
        out[f"{kind}_peak"] = float(np.max(peak[kind]) / mid)
        out[f"{kind}_mid"] = float(mid)
    return out


def time_trajectory(cfg: DmpConfig, seeds: int) -> float:
    times = []
    for seed in range(seeds):
        t0 = time.process_time()  # CPU time: these machines are shared
        dmp_object_trajectory(np.random.default_rng(seed), 351, FPS, WORKSPACE, cfg)
        times.append(time.process_time() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--segments", type=int, default=3)
    ap.add_argument("--max-speed", type=float, default=0.03, help="m/s, waypoint velocities (small, as the paper's)")
    ap.add_argument("--max-angular-speed", type=float, default=0.1, help="rad/s, waypoint angular velocities")
    args = ap.parse_args()
    print("| segment_s | linear: waypoint / mid median (median, max; peak) | angular (same) "
          "| mid medians (m/s, rad/s per frame) | dmp_object_trajectory 351 frames, CPU ms |")
    print("|---|---|---|---|---|")
    for segment_s in (1.0, 200.0 / 30.0):
        cfg = DmpConfig(segment_s=segment_s, weight_scale=500.0, position_scale=0.25, rotation_scale=1.0,
                            max_waypoint_rotation_deg=180.0, max_speed=args.max_speed,
                            max_angular_speed=args.max_angular_speed)
        r = measure(cfg, args.seeds, args.segments)
        ms = 1000.0 * time_trajectory(cfg, args.seeds)
        print(f"| {segment_s:.3f} | {r['linear_median']:.2f}, {r['linear_max']:.2f}; {r['linear_peak']:.1f} "
              f"| {r['angular_median']:.2f}, {r['angular_max']:.2f}; {r['angular_peak']:.1f} "
              f"| {r['linear_mid']:.4f}, {r['angular_mid']:.4f} | {ms:.0f} |")


if __name__ == "__main__":
    main()
