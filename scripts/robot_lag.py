"""How far behind the box each reference is: for every seed's run (``make robot-results`` folders), the visible
phase's reference position error (RMS, mm) and the time shift of the true path that fits the reference best
(s: the reference's lag), per variant; and the reference error split into the part a pure delay of the true path
explains and the rest (view-locked bias, noise).

Run: ``PYTHONPATH=. .venv/bin/python scripts/robot_lag.py data/robot-seeds [--seeds 0 1 ...]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py
import numpy as np

from pandaloop.outputs import LABELS
from pandaloop.perception import phase_of

SHIFTS = np.arange(0, 1501, 10)  # ms


def lag_figures(g) -> tuple[float, float, float]:
    """(reference error RMS mm, best delay s, error RMS at that delay mm) over the visible phase."""
    tk = g["ticks"]
    p_ref = tk["T_wo_ref"][()][:, :3, 3]
    p_gt = tk["T_wo_gt"][()][:, :3, 3]
    vis = np.array([phase_of(c) == 0 for c in tk["cover"][()]]) & (tk["ref_valid"][()] > 0)
    idx = np.flatnonzero(vis)
    idx = idx[idx >= SHIFTS[-1]]
    if not idx.size:
        return float("nan"), float("nan"), float("nan")
    rms = [float(np.sqrt(np.mean(np.sum((p_ref[idx] - p_gt[idx - s]) ** 2, axis=1)))) for s in SHIFTS]
    best = int(np.argmin(rms))
    return 1000.0 * rms[0], SHIFTS[best] / 1000.0, 1000.0 * rms[best]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path)
    ap.add_argument("--seeds", type=int, nargs="*")
    args = ap.parse_args()
    dirs = sorted((d for d in args.runs.glob("seed*") if (d / "run.h5").exists()),
                  key=lambda d: int(d.name[4:]) if d.name[4:].isdigit() else 1 << 30)
    print("| seed | variant | reference error visible, RMS (mm) | best-fitting delay of the true path (s) | "
          "error left at that delay (mm) |\n|---|---|---|---|---|")
    out: dict[str, list[tuple[float, float, float]]] = {}
    for d in dirs:
        if not d.name[4:].isdigit() or (args.seeds and int(d.name[4:]) not in args.seeds):
            continue
        with h5py.File(d / "run.h5") as f:
            for name in ("per_frame", "per_frame_limited", "tracker"):
                if name in f:
                    e0, lag, e1 = lag_figures(f[name])
                    out.setdefault(name, []).append((e0, lag, e1))
                    print(f"| {d.name[4:]} | {LABELS[name]} | {e0:.0f} | {lag:.2f} | {e1:.0f} |")
    print("\nMedian over the seeds:\n\n| variant | reference error (mm) | delay (s) | error left (mm) |\n"
          "|---|---|---|---|")
    for name, rows in out.items():
        a = np.array(rows)
        print(f"| {LABELS[name]} | " + " | ".join(f"{np.nanmedian(a[:, i]):.{2 if i == 1 else 0}f}"
                                                  for i in range(3)) + " |")


if __name__ == "__main__":
    main()
