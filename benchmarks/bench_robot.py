"""The closed-loop Panda experiment over several seeds: error / smoothness per reference, and the simulation's
real-time factor (issue 15).

Run: ``PYTHONPATH=. LP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_robot.py --seeds 0 1 2 3 4 --out
data/robot-seeds`` (the bundled ``panda_tracking`` scenario, videos off). Prints one markdown table: per seed and
reference the visible / partial / occluded translation-error RMS (mm), the angle-error RMS (deg), the hand's
linear acceleration RMS, the time with no valid reference, whether the run stayed within the joint limits and
the real-time factor (simulated / wall seconds of that run, on this machine, with whatever else runs on it).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from robot.config import load_run_config
from robot.loop import LoopStopped
from robot.outputs import LABELS
from robot.run import run_scenario


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--config", default="panda_tracking")
    args = ap.parse_args()
    print("| seed | reference | err t RMS vis / partial / occl (mm) | err angle RMS vis / partial / occl (deg) | "
          "hand acc lin RMS (m/s^2) | no valid ref (s) | joint limits kept | real-time factor |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in args.seeds:
        cfg = replace(load_run_config(args.config), seed=seed, video=False)
        out = args.out / f"seed{seed}"
        try:
            run_scenario(cfg, out, f"{args.config} seed {seed}", overwrite=True)
        except LoopStopped as exc:
            print(f"<!-- {exc} -->")
        s = json.loads((out / "summary.json").read_text())
        for name, m in s["variants"].items():
            ph = m["phases"]
            et = " / ".join(f"{ph[p]['err_t_rms_mm']:.0f}" if ph[p]["err_t_rms_mm"] is not None else "-"
                            for p in ("visible", "partial", "occluded"))
            er = " / ".join(f"{ph[p]['err_r_rms_deg']:.1f}" if ph[p]["err_r_rms_deg"] is not None else "-"
                            for p in ("visible", "partial", "occluded"))
            print(f"| {seed} | {LABELS[name]} | {et} | {er} | {m['hand_acc_lin_rms']:.3f} | "
                  f"{m['no_valid_reference_s']:.1f} | {'yes' if m['within_joint_limits'] else 'no'} | "
                  f"{m['real_time_factor']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
