"""The closed-loop Panda experiment over several seeds: error / smoothness per reference, and the simulation's
real-time factor (issue 15).

Run: ``PYTHONPATH=. LP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_robot.py --seeds 0 1 2 3 4 --out
data/robot-seeds`` (the bundled ``panda_tracking`` scenario, videos off). Prints markdown tables: per seed and
reference the visible / partial / occluded relative-pose error RMS of the hand (mm, deg), the reference's own
error RMS (``T_wo_ref`` vs the object's true pose, mm, deg), the reference's jump at estimate arrivals, the
hand's linear acceleration RMS, the time with no valid reference, whether the run stayed within the joint
limits and the real-time factor (simulated / wall seconds of that run, on this machine, with whatever else runs
on it, the load average printed with it); then the mean and standard deviation over the seeds
(mean±std) and the median.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from robot.config import load_run_config
from robot.loop import LoopStopped
from robot.outputs import LABELS
from robot.run import run_scenario

PH = ("visible", "partial", "occluded")


def row(m: dict) -> dict:
    """The benchmark's numbers of one variant's metrics."""
    ph, rf = m["phases"], m["reference"]["phases"]
    out = {f"hand_t_{p}": ph[p]["err_t_rms_mm"] for p in PH} | {f"hand_r_{p}": ph[p]["err_r_rms_deg"] for p in PH}
    out |= {f"ref_t_{p}": rf[p]["err_t_rms_mm"] for p in PH} | {f"ref_r_{p}": rf[p]["err_r_rms_deg"] for p in PH}
    out |= {"jump_t": m["reference"]["jump_at_arrival_t_rms_mm"], "jump_r": m["reference"]["jump_at_arrival_r_rms_deg"],
            "acc": m["hand_acc_lin_rms"], "acc_r": m["hand_acc_ang_rms"], "novalid": m["no_valid_reference_s"],
            "rtf": m["real_time_factor"], "limits": m["within_joint_limits"]}
    return {k: (float("nan") if v is None else v) for k, v in out.items()}


def cells(r: dict, f=None) -> list[str]:
    """Table cells of ``row``'s numbers; ``f(key, digits)`` formats one (default: the value)."""
    f = f or (lambda k, d: f"{r[k]:.{d}f}")
    three = lambda pre, d: " / ".join(f(f"{pre}_{p}", d) for p in PH)  # noqa: E731
    return [three("hand_t", 0), three("hand_r", 1), three("ref_t", 0), three("ref_r", 1),
            f"{f('jump_t', 1)} / {f('jump_r', 2)}", f"{f('acc', 3)} / {f('acc_r', 2)}", f("novalid", 1)]


HEAD = ("| {first} | reference | hand err t RMS vis / part / occl (mm) | hand err angle RMS (deg) | reference err t "
        "RMS vis / part / occl (mm) | reference err angle RMS (deg) | reference jump at arrival RMS (mm / deg) | "
        "hand acc RMS lin (m/s^2) / ang (rad/s^2) | no valid ref (s) |{extra}\n"
        "|---|---|---|---|---|---|---|---|---|{sep}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--config", default="panda_tracking")
    args = ap.parse_args()
    print(HEAD.format(first="seed", extra=" joint limits kept | real-time factor (load avg) |", sep="---|---|"))
    rows: dict[str, list[dict]] = {}
    for seed in args.seeds:
        cfg = replace(load_run_config(args.config), seed=seed, video=False)
        out = args.out / f"seed{seed}"
        try:
            run_scenario(cfg, out, f"{args.config} seed {seed}", overwrite=True)
        except LoopStopped as exc:
            print(f"<!-- {exc} -->")
        load = os.getloadavg()[0]
        s = json.loads((out / "summary.json").read_text())
        for name, m in s["variants"].items():
            r = row(m)
            rows.setdefault(name, []).append(r)
            stop = f" (stopped at {m['simulated_s']:.1f} s)" if m["stopped"] else ""
            print(f"| {seed} | {LABELS[name]}{stop} | " + " | ".join(cells(r)) +
                  f" | {'yes' if r['limits'] else 'no'} | {r['rtf']:.2f} ({load:.1f}) |", flush=True)
    print()
    print(HEAD.format(first="seeds", extra="", sep=""))
    seeds = " ".join(map(str, args.seeds))
    for name, rs in rows.items():
        mean = {k: float(np.nanmean([r[k] for r in rs])) for k in rs[0] if k != "limits"}
        std = {k: float(np.nanstd([r[k] for r in rs])) for k in rs[0] if k != "limits"}
        med = {k: float(np.nanmedian([r[k] for r in rs])) for k in rs[0] if k != "limits"}
        print(f"| {seeds} | {LABELS[name]} | " +
              " | ".join(cells(mean, lambda k, d, m=mean, sd=std: f"{m[k]:.{d}f}±{sd[k]:.{d}f}")) + " |")
        print(f"| {seeds} (median) | {LABELS[name]} | " + " | ".join(cells(med)) + " |")


if __name__ == "__main__":
    main()
