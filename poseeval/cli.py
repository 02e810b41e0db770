"""``tracker eval DATASET RESULTS.csv [RESULTS2.csv ...]`` (and ``python -m poseeval eval``): BOP19 AR and
precision of results files. Thin: parses arguments, calls :func:`poseeval.scoring.evaluate`, prints tables,
writes JSON."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from posecore.cli import (
    add_engine_options,
    add_scenes_option,
    check_number,
    check_output_path,
    engine_from_args,
    progress_bar,
)
from posecore.errors import UserError
from poseeval.metrics import METRICS, headline_metrics


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``eval`` subcommand on an argparse ``subparsers`` object (sets ``func=run``)."""
    p = subparsers.add_parser(
        "eval", help="score BOP results files (VSD, MSSD, MSPD: average recall and precision)",
        description="Score BOP results CSVs against a BOP dataset with bop_toolkit's BOP19 errors and matching; "
                    "reports average recall (AR) and precision (the mean over thresholds of matched / submitted; not "
                    "BOP/COCO's average precision). "
                    "Several results files give a comparison table.")
    p.add_argument("dataset", type=Path, help="BOP dataset folder (camera.json, models/, test/...)")
    p.add_argument("results", type=Path, nargs="+", help="results CSV(s): scene_id,im_id,obj_id,score,R,t,time")
    p.add_argument("--out", type=Path, default=None, help="write the full report (JSON) here")
    p.add_argument("--visib-min", type=float, default=0.05,
                   help="GT instances with visib_fract below this are not targets (default 0.05, the paper; "
                        "BOP uses 0.1); ignored with --targets bop19")
    p.add_argument("--metrics", default=",".join(headline_metrics()),
                   help=f"comma-separated subset of {','.join(METRICS)} (default: {','.join(headline_metrics())}; "
                   "AR is their mean)")
    p.add_argument("--targets", choices=("all", "bop19"), default="all",
                   help="all: every visible GT instance in every frame (default); bop19: test_targets_bop19.json")
    # one token only: the results files are positional and may follow the option
    add_scenes_option(p, what="scenes to score", spaces=False)
    p.add_argument("--split", default="test", help="dataset split folder (default test)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes, one scene at a time each (default: the number of CPUs)")
    add_engine_options(p)
    p.add_argument("--strict", action="store_true", help="reject a results file with any bad row "
                                                         "(default: skip bad rows and report them)")
    p.add_argument("--breakdown", choices=("none", "object", "scene", "both"), default="object",
                   help="per-object / per-scene tables for a single results file (default object)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from posebop.results import summarize_problems
    from poseeval import report
    from poseeval.scoring import EvalSettings, evaluate

    check_number("--visib-min", args.visib_min, 0.0, 1.0)
    check_number("--workers", args.workers, 1)
    metrics = tuple(m.strip().lower() for m in args.metrics.split(",") if m.strip())
    scenes = tuple(args.scenes) if args.scenes is not None else None
    if args.out:
        check_output_path(args.out, "--out")
    try:
        settings = EvalSettings(visib_min=args.visib_min, targets=args.targets, metrics=metrics, scene_ids=scenes,
                                split=args.split, workers=args.workers, strict=args.strict)
    except UserError:
        raise
    except ValueError as exc:  # an unknown metric
        raise UserError(f"--metrics: {exc}") from None
    t0 = time.perf_counter()
    with engine_from_args(args) as engine, progress_bar(args, "scenes", "sc") as progress:
        results = evaluate(args.dataset, args.results, settings, progress=progress, engine=engine)
    for r in results:
        if r.problems:
            print(f"{r.path or r.name}: skipped {len(r.problems)} of {r.counts['rows']} rows:\n  "
                  + "\n  ".join(summarize_problems(r.problems)), file=sys.stderr)
    print(report.summary_table(results))
    print("AR and precision in % (the --out JSON holds them as fractions)")
    if len(results) == 1 and args.breakdown != "none":
        for by in (("object", "scene") if args.breakdown == "both" else (args.breakdown,)):
            print()
            print(report.breakdown_table(results[0], by))
    print()
    for r in results:
        print(report.counts_line(r))
    print(f"evaluated in {time.perf_counter() - t0:.1f} s")
    if args.out:
        report.write_json(args.out, report.to_json(results, settings, str(args.dataset)))
        print(f"wrote {args.out}")
    return 0
