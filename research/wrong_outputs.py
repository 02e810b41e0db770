"""``python -m research.wrong_outputs``: where each estimator profile's wrong outputs fall, over measurement seeds,
beside real CosyPose's (the table of results/calibration.md).

For each profile, dataset and seed: ``synth measure`` (into ``--work``; reused when its CSV is there) and ``synth
wrong-report`` against the GT; with ``--real-stream`` the authors' static stream is converted
(``research.real_streams``) and reported with the median reference. Prints a markdown table (mean +- sd over
seeds) and writes every figure to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from posebop.cli import ArgumentParser, add_common_options, check_output_path, run_cli
from posebop.jsonio import write_json
from research.real_streams import convert_stream
from synth.measure.dataset import measure_dataset, results_name
from synth.measure.profile import load_profile
from synth.measure.wrong_outputs import wrong_report

COLUMNS = ("smallest quintile", "2nd-5th quintiles", "smallest / others", "dropping the smallest 20 % removes",
           "label not in the scene", "P(wrong at k+1 | wrong at k)", "wrong rate")


def _row(fig: dict) -> list[float]:
    q = fig["quintile_rates"]
    return [q[0], float(np.mean(q[1:])), fig["smallest_over_others"], fig["drop_smallest_quintile_removes"],
            fig["kinds"]["not_in_scene"], fig["persistence"]["p_wrong_given_wrong"], fig["wrong_rate"]]


def _cell(values: list[float], digits: int = 2) -> str:
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"


def measure_and_report(datasets: list[Path], profiles: list[str], seeds: list[int], work: Path,
                       workers: int = 1) -> dict:
    """{profile: {dataset name: [figures per seed]}} (measurements cached in ``work``)."""
    out: dict = {}
    for prof in profiles:
        profile = load_profile(prof)
        for ds in datasets:
            figs = []
            for seed in seeds:
                folder = work / f"seed{seed}"
                csv = folder / results_name(profile.method, ds.resolve().name, "test")
                # the profile name in the folder: two profiles may share a method (file) name
                csv = folder / prof / csv.name
                if not csv.is_file():
                    measure_dataset(ds, profile, csv.parent, seed=seed, progress=False, workers=workers)
                figs.append(wrong_report(csv, ds)["figures"])
            out.setdefault(prof, {})[ds.resolve().name] = figs
    return out


def _cells(figs: list[dict]) -> list[str]:
    rows = np.array([_row(f) for f in figs], float).T
    cells = [_cell(list(v), 3 if k == 4 else 2) for k, v in enumerate(rows)]
    cells[2] = cells[2].replace(" ±", "x ±", 1) if "±" in cells[2] else cells[2] + "x"
    return cells


def format_table(results: dict, real: dict | None) -> str:
    lines = ["| estimates | " + " | ".join(COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    if real is not None:
        lines.append("| real CosyPose, the authors' static stream (median reference) | "
                     + " | ".join(_cells([real])) + " |")
    for prof, by_ds in results.items():
        for name, figs in by_ds.items():
            lines.append(f"| `{prof}`, {name} ({len(figs)} seeds) | " + " | ".join(_cells(figs)) + " |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m research.wrong_outputs",
                       description="Wrong-output figures of estimator profiles over seeds, beside real CosyPose's.")
    p.add_argument("datasets", nargs="+", help="BOP datasets with ground truth")
    p.add_argument("--profiles", nargs="+", default=["cosypose", "cosypose-misspecified", "cosypose-uniform"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--work", required=True, help="folder for the simulated estimates (reused when present)")
    p.add_argument("--real-stream", help="the authors' static stream folder (frames_prediction.p, ...)")
    p.add_argument("--out", help="write every figure to this JSON file")
    p.add_argument("--workers", type=int, default=1)
    add_common_options(p)
    return p


def _run(args: argparse.Namespace) -> int:
    if args.out:
        check_output_path(Path(args.out))
    work = Path(args.work)
    results = measure_and_report([Path(d) for d in args.datasets], args.profiles, args.seeds, work, args.workers)
    real = None
    if args.real_stream:
        csv = work / "real" / "cosypose_RealStatic-test.csv"
        convert_stream(Path(args.real_stream), csv)
        real = wrong_report(csv)["figures"]
    print(format_table(results, real))
    if args.out:
        write_json(Path(args.out), {"profiles": results, "real": real})
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("wrong_outputs", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
