"""``python -m research.calibration``: the tables of results/calibration.md, for each estimator profile over
measurement seeds, beside real CosyPose's.

For each profile, dataset and seed: ``synth measure`` into ``--work`` (reused when its CSV is there), then

- where the wrong outputs fall (``synth wrong-report`` against the GT); with ``--real-stream`` the authors'
  static stream is converted (``research.real_streams``) and reported with the median reference;
- how the errors persist on the static dataset (``synth measure-report``; ``--persistence``);
- per-frame recall / precision on every scene (``tracker eval``'s settings: visib >= 0.05, all frames, VSD /
  MSSD / MSPD; ``--per-frame``; each evaluation cached beside its CSV).

Prints markdown tables (mean +- sd over seeds) and writes every figure to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from posebop.jsonio import write_json
from posebop.results import results_name
from posecore.cli import ArgumentParser, add_common_options, check_output_path, run_cli
from research.real_streams import convert_stream
from synth.api import load_profile, measure_dataset, wrong_report

WRONG_COLUMNS = ("smallest quintile", "2nd-5th quintiles", "smallest / others", "dropping the smallest 20 % removes",
                 "label not in the scene", "P(wrong at k+1 | wrong at k)", "wrong rate")
PAPER_PER_FRAME = {"SynthHOPEStatic": (0.53, 0.69), "SynthHOPEDynamic": (0.44, 0.66)}
PERSISTENCE_ROWS = ([("corr., view change < 1 deg", "correlation_by_view", "<1")]
                    + [(f"corr., view change {b} deg", "correlation_by_view", b) for b in ("1", "5", "10", "20")]
                    + [("view change at 1/e (deg)", "one_over_e_deg", None)]
                    + [(f"autocorrelation lag {k}", "autocorrelation", k) for k in ("1", "10", "30")]
                    + [("non-gross scatter (mm / deg)", "scatter", None)])
AXES = ("x", "y", "z", "rot")


def _csv(work: Path, profile: str, dataset: Path, seed: int) -> Path:
    """Where one measurement lives: the profile's name in the folder (two profiles may share a file name)."""
    method = load_profile(profile).method
    return work / f"seed{seed}" / profile / results_name(method, dataset.resolve().name, "test")


def measure(datasets: list[Path], profiles: list[str], seeds: list[int], work: Path, workers: int = 1) -> None:
    for prof in profiles:
        profile = load_profile(prof)
        for ds in datasets:
            for seed in seeds:
                csv = _csv(work, prof, ds, seed)
                if not csv.is_file():
                    measure_dataset(ds, profile, csv.parent, seed=seed, progress=False, workers=workers)


def _cached(path: Path, compute):
    if path.is_file():
        return json.loads(path.read_text())
    result = compute()
    write_json(path, result)
    return result


def _row(fig: dict) -> list[float]:
    q = fig["quintile_rates"]
    return [q[0], float(np.mean(q[1:])), fig["smallest_over_others"], fig["drop_smallest_quintile_removes"],
            fig["kinds"]["not_in_scene"], fig["persistence"]["p_wrong_given_wrong"], fig["wrong_rate"]]


def _cell(values, digits: int = 2) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ± {np.std(values, ddof=1):.{digits}f}"


def _wrong_cells(figs: list[dict]) -> list[str]:
    rows = np.array([_row(f) for f in figs], float).T
    cells = [_cell(list(v), 3 if k == 4 else 2) for k, v in enumerate(rows)]
    cells[2] = cells[2].replace(" ±", "x ±", 1) if "±" in cells[2] else cells[2] + "x"
    return cells


def wrong_table(results: dict, real: dict | None) -> str:
    lines = ["| estimates | " + " | ".join(WRONG_COLUMNS) + " |", "|---" * (len(WRONG_COLUMNS) + 1) + "|"]
    if real is not None:
        lines.append("| real CosyPose, the authors' static stream (median reference) | "
                     + " | ".join(_wrong_cells([real])) + " |")
    for prof, by_ds in results.items():
        for name, figs in by_ds.items():
            lines.append(f"| `{prof}`, {name} ({len(figs)} seeds) | " + " | ".join(_wrong_cells(figs)) + " |")
    return "\n".join(lines)


def persistence_table(results: dict) -> str:
    from synth.api import REAL_COSYPOSE

    profiles = list(results)
    lines = ["| figure | axis | real CosyPose | " + " | ".join(f"`{p}` ({len(results[p])} seeds)" for p in profiles)
             + " |", "|---" * (3 + len(profiles)) + "|"]
    for label, key, sub in PERSISTENCE_ROWS:
        for ax in AXES:
            real = _real_cell(REAL_COSYPOSE, key, sub, ax)
            cells = []
            for p in profiles:
                vals = [(f[key][sub] if sub is not None else f[key]).get(ax) for f in results[p]]
                cells.append(_cell(vals, 1 if key in ("one_over_e_deg", "scatter") else 2))
            lines.append(f"| {label} | {ax} | {real} | " + " | ".join(cells) + " |")
    g = [_cell([f["gross_fraction"] for f in results[p]], 3) for p in profiles]
    lines.append(f"| gross fraction (> 100 mm or > 30 deg) |  | ~{REAL_COSYPOSE['gross_fraction']:.2f} | "
                 + " | ".join(g) + " |")
    return "\n".join(lines)


def _real_cell(real: dict, key: str, sub, ax: str) -> str:
    import math

    if key == "correlation_by_view":
        if sub == "<1":
            lo, hi = real["corr_below_1deg"]
            return f"{lo:.2f}-{hi:.2f}"
        return f"~{math.exp(-float(sub) / real['decay_length_deg'][ax]):.2f}"
    if key == "one_over_e_deg":
        lo, hi = real["one_over_e_deg"][ax]
        return f"~{lo:.0f}" if lo == hi else f"{lo:.0f}-{hi:.0f}"
    if key == "autocorrelation":
        return f"{real['lag'][ax][int(sub)]:.2f}"
    return f"{real['scatter'][ax]:.1f}"


def per_frame_table(results: dict) -> str:
    lines = ["| profile | dataset | AR per seed | precision per seed | AR mean ± sd | precision mean ± sd | paper | "
             "within 0.02 |", "|---" * 8 + "|"]
    for prof, by_ds in results.items():
        for name, rows in by_ds.items():
            ar, pr = [r[0] for r in rows], [r[1] for r in rows]
            paper = PAPER_PER_FRAME.get(name)
            ok = "-" if paper is None else ("yes" if abs(np.mean(ar) - paper[0]) <= 0.02
                                            and abs(np.mean(pr) - paper[1]) <= 0.02 else "**no**")
            lines.append(f"| `{prof}` | {name} | " + " / ".join(f"{v:.3f}" for v in ar) + " | "
                         + " / ".join(f"{v:.3f}" for v in pr) + f" | {_cell(ar, 3)} | {_cell(pr, 3)} | "
                         + ("-" if paper is None else f"{paper[0]:.2f} / {paper[1]:.2f}") + f" | {ok} |")
    return "\n".join(lines)


def _evaluate(dataset: Path, csv: Path, workers: int) -> list[float]:
    from poseeval.scoring import EvalSettings, evaluate

    res = evaluate(dataset, [csv], EvalSettings(workers=workers))[0].summary()
    return [float(res["AR"]), float(res["precision"])]


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m research.calibration",
                       description="The estimator calibration tables: wrong outputs, persistence, per-frame "
                                   "recall / precision of profiles over seeds, beside real CosyPose's.")
    p.add_argument("datasets", nargs="+", type=Path, help="BOP datasets with ground truth (the first: static)")
    p.add_argument("--profiles", nargs="+", default=["cosypose", "cosypose-misspecified", "cosypose-uniform"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--work", type=Path, required=True, help="folder for estimates and cached figures")
    p.add_argument("--real-stream", type=Path, help="the authors' static stream folder (frames_prediction.p, ...)")
    p.add_argument("--persistence", action="store_true", help="also the persistence table (first dataset)")
    p.add_argument("--per-frame", action="store_true", help="also per-frame recall / precision (slow)")
    p.add_argument("--out", type=Path, help="write every figure to this JSON file")
    p.add_argument("--workers", type=int, default=1)
    add_common_options(p)
    return p


def _run(args: argparse.Namespace) -> int:
    from synth.api import persistence_report

    if args.out:
        check_output_path(args.out)
    work = args.work
    measure(args.datasets, args.profiles, args.seeds, work, args.workers)
    out: dict = {"wrong": {}, "persistence": {}, "per_frame": {}}
    for prof in args.profiles:
        for ds in args.datasets:
            name = ds.resolve().name
            csvs = [_csv(work, prof, ds, s) for s in args.seeds]
            out["wrong"].setdefault(prof, {})[name] = [
                _cached(c.with_suffix(".wrong.json"), lambda c=c, ds=ds: wrong_report(c, ds)["figures"]) for c in csvs]
            if args.per_frame:
                out["per_frame"].setdefault(prof, {})[name] = [
                    _cached(c.with_suffix(".eval.json"), lambda c=c, ds=ds: _evaluate(ds, c, args.workers))
                    for c in csvs]
        if args.persistence:
            ds = args.datasets[0]
            out["persistence"][prof] = [_cached(c.with_suffix(".persistence.json"),
                                                lambda c=c, ds=ds: persistence_report(ds, c)["figures"])
                                        for c in (_csv(work, prof, ds, s) for s in args.seeds)]
    real = None
    if args.real_stream:
        csv = work / "real" / "cosypose_RealStatic-test.csv"
        convert_stream(args.real_stream, csv)
        real = wrong_report(csv)["figures"]
    out["real"] = real
    print(wrong_table(out["wrong"], real))
    if args.persistence:
        print()
        print(persistence_table(out["persistence"]))
    if args.per_frame:
        print()
        print(per_frame_table(out["per_frame"]))
    if args.out:
        write_json(args.out, out)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("calibration", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
