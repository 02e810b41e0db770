"""``python -m research``: the paper's tables and figures (sweeps, tuned operating points in OUT/tuned/*.yaml,
mean +- std over seeds, ablation, overlays). The research harness: run from the repository root, not installed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from posecore.cli import (
    ArgumentParser,
    add_common_options,
    add_engine_options,
    add_scenes_option,
    check_options,
    check_output_path,
    engine_from_args,
    progress_bar,
    run_cli,
)
from posecore.errors import UserError
from research.experiments import run_experiments

_OPTION_RANGES = {"workers": (1, None, False), "tune_scenes": (1, None, False), "score_scenes": (0, None, False)}


def _run(args: argparse.Namespace) -> int:
    check_options(args, _OPTION_RANGES)
    if args.static is None and args.dynamic is None:
        raise UserError("give --static DATASET and/or --dynamic DATASET")
    for opt, ds, det in (("--static-detections", args.static, args.static_detections),
                         ("--dynamic-detections", args.dynamic, args.dynamic_detections)):
        if det and ds is None:
            raise UserError(f"{opt}: give its dataset too ({opt.split('-detections')[0]} DATASET)")
        for f in det or ():
            if not Path(f).is_file():
                raise UserError(f"{opt} {f}: file is missing")
    if (args.static_detections or args.dynamic_detections) and (args.profiles or args.seeds):
        raise UserError("--profiles / --seeds simulate the estimates; with --static-detections / "
                        "--dynamic-detections (one CSV per seed) leave them out")
    seeds = args.seeds or [0, 1, 2]
    if len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds: repeated seed in {seeds}")
    check_output_path(args.out, "--out", folder=True)

    def pair(ds, det):
        return None if ds is None else (Path(ds), [Path(d) for d in det or ()])

    with engine_from_args(args) as engine, progress_bar(args, "tracker runs", "run") as progress:
        path = run_experiments(pair(args.static, args.static_detections),
                               pair(args.dynamic, args.dynamic_detections), args.out, workers=engine,
                               n_tune=args.tune_scenes, ablation=not args.no_ablation, video_dir=args.work,
                               fit_covariance=args.fit_covariance, profiles=args.profiles, seeds=seeds,
                               measurements=args.measurements, score_scenes=args.score_scenes,
                               commands=[" ".join(["python -m research", *sys.argv[1:]])],
                               out_dir_text=str(args.out), progress=progress)
    print(path.read_text())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="python -m research",
                            description="The paper's tables and figures: sweeps of the tracker's variants, tuned "
                                        "operating points (OUT/tuned/*.yaml), mean +- std over measurement seeds, "
                                        "the covariance ablation, overlays. Run from the repository root.")
    parser.add_argument("--static", type=Path, help="SynthHOPEStatic-like dataset")
    parser.add_argument("--static-detections", type=Path, nargs="+",
                   help="its per-frame estimates (BOP CSVs, one per seed, the first tunes); default: simulated "
                        "with --profiles and --seeds")
    parser.add_argument("--dynamic", type=Path, help="SynthHOPEDynamic-like dataset")
    parser.add_argument("--dynamic-detections", type=Path, nargs="+", help="as --static-detections")
    parser.add_argument("--profiles", nargs="+", default=None,
                   help="synth measure profiles to simulate the estimates with (default: cosypose, and "
                        "cosypose-misspecified where bundled)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                   help="measurement seeds (default 0 1 2); the first tunes, the others re-run the chosen configs")
    parser.add_argument("--measurements", type=Path, default=None,
                   help="where the simulated estimates go: the first seed here, the others in seedS/ "
                        "(default WORK/measurements)")
    parser.add_argument("--out", type=Path, default=Path("results"),
                   help="tables, tuned configs (OUT/tuned), figures; a rerun on the same inputs rewrites them "
                        "identically")
    parser.add_argument("--work", type=Path, default=None,
                        help="tracker runs, row CSVs, videos, cache (default OUT/work)")
    parser.add_argument("--workers", type=int, default=2, help="processes for tracker runs and evaluation")
    add_engine_options(parser)
    parser.add_argument("--tune-scenes", type=int, default=3, metavar="N",
                        help="number of tuning scenes: the first N scenes tune, the others score (default 3)")
    add_scenes_option(parser, "--score-scenes", default_text="all but the tuning scenes; a tuning scene is refused",
                      what="scenes to score")
    parser.add_argument("--no-ablation", action="store_true", help="skip the covariance-model ablation")
    parser.add_argument("--fit-covariance", action="store_true",
                   help="also try the chosen variants with sigma(n_px) fitted to the estimates on the tuning scenes")
    add_common_options(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_cli("research", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
