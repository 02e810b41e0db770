"""``synth``: generate, validate, inspect and measure (simulated estimator) synthetic BOP video datasets.
Thin: parsing and printing only."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from posecore.cli import (
    EXIT_BAD_INPUT,
    ArgumentParser,
    add_common_options,
    add_engine_options,
    add_renamed_option,
    add_scenes_option,
    check_options,
    engine_from_args,
    run_cli,
    show_progress,
)
from posecore.errors import ConfigError

__all__ = ["EXIT_BAD_INPUT", "build_parser", "main"]

# Numeric options outside the config and their meaningful ranges: (lo, hi, lo excluded).
_OPTION_RANGES = {"workers": (1, None, False), "every": (1, None, False), "seed": (0, None, False),
                  "num_scenes": (0, None, False), "bootstrap": (0, None, False),
                  "scene": (0, None, False), "downscale": (1, None, False),
                  "min_support": (0.0, 1.0, True)}

DESCRIPTION = ("Generate, validate, inspect and measure synthetic BOP-format video datasets of the HOPE objects "
               "(rendered with MuJoCo), and simulate a per-frame pose estimator on them.")


def _overrides(args: argparse.Namespace) -> list[str]:
    sets = list(args.set or [])
    for flag, key in (("seed", "seed"), ("num_scenes", "scenes"), ("frames", "scene.frames"),
                      ("models_dir", "models_dir")):
        value = getattr(args, flag, None)
        if value is not None:
            sets.append(f"{key}={value}")
    return sets


def cmd_generate(args: argparse.Namespace) -> int:
    from synth.bundled import resolve_config
    from synth.config import load_config

    config_path = resolve_config(args.config)
    cfg = load_config(config_path, _overrides(args))
    if args.backend:
        from poserender.backend import select_backend

        select_backend(args.backend)
    elif cfg.scene.render.backend != "auto":
        from poserender.backend import select_backend

        select_backend(cfg.scene.render.backend)
    from synth.generate import check_scene_inputs, generate_dataset

    try:  # fail on bad models, meshes, depth range or trajectory files before anything is written
        models = check_scene_inputs(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{config_path}: {exc}") from None
    with engine_from_args(args) as engine:
        report = generate_dataset(cfg, Path(args.out), workers=args.workers, overwrite=args.overwrite,
                                  progress=show_progress(args), models=models, engine=engine)
    print(report)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from synth.validate import validate_dataset

    report = validate_dataset(Path(args.dataset), split=args.split, geometry=not args.format_only,
                              every=args.every, workers=args.workers, progress=show_progress(args))
    print(report)
    return 0 if report.ok else 1


def cmd_configs(args: argparse.Namespace) -> int:
    from synth.bundled import CONFIGS_DIR, config_description, config_names

    names = config_names()
    width = max(map(len, names), default=0) + 2
    for name in names:
        print(f"{name:{width}s}{config_description(name)}")
    if args.verbose:
        print(f"(in {CONFIGS_DIR})")
    return 0


def cmd_build_assets(args: argparse.Namespace) -> int:
    from synth.objects.build import build_assets, default_assets_dir

    written = build_assets(Path(args.out) if args.out else None)
    print(f"wrote {len(written)} files of the HOPE stand-in assets to {args.out or default_assets_dir()}")
    return 0


def cmd_measure(args: argparse.Namespace) -> int:
    from synth.measure import load_profile, measure_dataset

    profile = load_profile(args.profile, args.set or [])
    with engine_from_args(args) as engine:
        report = measure_dataset(Path(args.dataset), profile, Path(args.out), seed=args.seed, split=args.split,
                                 scene_ids=args.scenes, progress=show_progress(args), workers=args.workers,
                                 engine=engine)
    print(report)
    return 0


def cmd_measure_report(args: argparse.Namespace) -> int:
    from posecore.cli import check_output_path
    from synth.measure.persistence import format_persistence, persistence_report, write_persistence_json

    if args.out:
        check_output_path(Path(args.out))
    report = persistence_report(Path(args.dataset), Path(args.csv), split=args.split, scenes=args.scenes,
                                reference=args.reference, bootstrap=args.bootstrap)
    print(format_persistence(report))
    if args.out:
        write_persistence_json(Path(args.out), report)
        print(f"wrote {args.out}")
    return 0


def cmd_wrong_report(args: argparse.Namespace) -> int:
    from posebop.jsonio import write_json
    from posecore.cli import check_output_path
    from synth.measure.wrong_outputs import format_wrong_report, wrong_report

    if args.out:
        check_output_path(Path(args.out))
    report = wrong_report(Path(args.csv), None if args.dataset is None else Path(args.dataset),
                          reference=args.reference, split=args.split, scenes=args.scenes,
                          min_support=args.min_support)
    print(format_wrong_report(report))
    if args.out:
        write_json(Path(args.out), report)
        print(f"wrote {args.out}")
    return 0


def cmd_stats(args: argparse.Namespace) -> int:
    from posecore.cli import check_output_path
    from synth.stats import format_stats, motion_stats, write_stats_json

    if args.out:  # before the statistics are computed and printed
        check_output_path(Path(args.out))
    stats = motion_stats(Path(args.dataset), split=args.split, scenes=args.scenes, reference=args.reference)
    print(format_stats(stats))
    if args.out:
        write_stats_json(Path(args.out), stats)
        print(f"wrote {args.out}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from posecore.cli import progress_bar
    from poseview.recording import write_scene_view

    with progress_bar(args, "frames", "fr") as progress:
        frames = write_scene_view(Path(args.dataset), args.scene, Path(args.out) if args.out else None,
                                  split=args.split, downscale=args.downscale, spawn=args.spawn, progress=progress)
    print(f"logged {frames} frames of scene {args.scene}" + (f" to {args.out}" if args.out else ""))
    return 0


def _add_generate(sub: argparse._SubParsersAction) -> None:
    g = sub.add_parser("generate", help="render a dataset described by a YAML config")
    g.add_argument("config", help="YAML file (see docs/config.md), or the name of a bundled config "
                                  "(see 'synth configs'), e.g. synth_hope_static")
    g.add_argument("--out", required=True, help="dataset folder (created; finished scenes are kept)")
    g.add_argument("--seed", type=int, help="random seed of the dataset (the config key seed)")
    g.add_argument("--num-scenes", dest="num_scenes", type=int, metavar="N",
                   help="number of scenes, ids 0 to N-1 (the config key scenes)")
    g.add_argument("--frames", type=int, help="frames per scene (the config key scene.frames)")
    add_renamed_option(g, "--scenes", "--num-scenes N", "--scenes takes scene ids on every other command")
    g.add_argument("--models-dir", dest="models_dir", help="a BOP models/ folder to use instead of the bundled")
    g.add_argument("--workers", type=int, default=1, help="processes, one scene each (default 1)")
    g.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key (repeatable)")
    g.add_argument("--overwrite", action="store_true", help="re-render scenes that are already finished")
    g.add_argument("--backend", choices=("egl", "osmesa"), help="force the GL backend")
    add_engine_options(g)
    g.set_defaults(func=cmd_generate)


def _add_validate(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("validate", help="check a BOP dataset's files and their consistency")
    v.add_argument("dataset", help="BOP dataset folder")
    v.add_argument("--split", default="test", help="dataset split folder (default test)")
    v.add_argument("--format-only", action="store_true", help="skip the pose/mask/depth consistency checks")
    v.add_argument("--every", type=int, default=1, help="check geometry on every n-th image (default 1)")
    v.add_argument("--workers", type=int, default=1, help="processes, one scene each (default 1)")
    v.set_defaults(func=cmd_validate)


def _add_configs(sub: argparse._SubParsersAction) -> None:
    c = sub.add_parser("configs", help="list the bundled dataset configs (usable by name in 'synth generate')")
    c.set_defaults(func=cmd_configs)


def _add_build_assets(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("build-assets", help="rebuild the bundled HOPE stand-in models (deterministic)")
    b.add_argument("--out", help="output folder (default: the bundled assets/hope)")
    b.set_defaults(func=cmd_build_assets)


def _add_measure(sub: argparse._SubParsersAction) -> None:
    m = sub.add_parser("measure", help="simulate a per-frame pose estimator (BOP results CSV + sidecar)")
    m.add_argument("dataset", help="BOP dataset with ground truth (scene_gt.json, scene_gt_info.json)")
    m.add_argument("--profile", default="cosypose", help="bundled profile name or a YAML file (default cosypose)")
    m.add_argument("--out", required=True, help="output folder for {method}_{dataset}-{split}.csv + sidecar")
    m.add_argument("--seed", type=int, default=0, help="random seed of the simulated estimator (default 0)")
    m.add_argument("--split", default="test", help="dataset split folder (default test)")
    add_scenes_option(m, what="scenes to measure")
    m.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a profile key (repeatable)")
    m.add_argument("--workers", type=int, default=1, help="processes, one scene each (same bytes for any number)")
    add_engine_options(m)
    m.set_defaults(func=cmd_measure)


def _add_measure_report(sub: argparse._SubParsersAction) -> None:
    from synth.measure.persistence import REFERENCE_CHOICES as REFERENCE_CHOICES_ERRORS

    r = sub.add_parser("measure-report", help="how a per-frame estimator's errors persist over frames and views "
                       "(any results CSV against the dataset's GT), beside real CosyPose's")
    r.add_argument("dataset", help="BOP dataset with ground truth (scene_gt.json, scene_camera.json)")
    r.add_argument("csv", help="BOP results CSV of a per-frame estimator on that dataset (e.g. from 'synth measure')")
    r.add_argument("--split", default="test", help="dataset split folder (default test)")
    add_scenes_option(r, what="scenes to analyse")
    r.add_argument("--reference", choices=REFERENCE_CHOICES_ERRORS, default="auto",
                   help="pose the errors are taken against: each track's robust median world pose (static "
                        "objects), the GT pose, or auto (median for tracks that do not move, GT for moving ones)")
    r.add_argument("--bootstrap", type=int, default=200,
                   help="resamples of the object tracks for the 90%% intervals (0: none; default 200)")
    r.add_argument("--out", help="also write everything (figures, fine curve, intervals, real figures) to this JSON")
    r.set_defaults(func=cmd_measure_report)


def _add_wrong_report(sub: argparse._SubParsersAction) -> None:
    w = sub.add_parser("wrong-report", help="where a per-frame estimator's wrong outputs fall (by visible pixel "
                       "count, visible fraction and kind) and how long they last, beside real CosyPose's")
    w.add_argument("csv", help="BOP results CSV with its sidecar (pixel counts; camera poses for --reference median)")
    w.add_argument("--dataset", help="BOP dataset with ground truth (scene_gt.json) for --reference gt")
    w.add_argument("--reference", choices=("auto", "gt", "median"), default="auto",
                   help="gt: the dataset's GT instances; median: instances found from the estimates' world poses "
                        "(data without GT); auto (default): gt with --dataset, else median")
    w.add_argument("--min-support", type=float, default=0.1,
                   help="median reference: share of frames a cluster needs to be an instance (default 0.1)")
    w.add_argument("--split", default="test", help="dataset split folder (default test)")
    add_scenes_option(w, what="scenes to analyse")
    w.add_argument("--out", help="also write the figures to this JSON file")
    w.set_defaults(func=cmd_wrong_report)


def _add_stats(sub: argparse._SubParsersAction) -> None:
    from synth.stats import REFERENCE_CHOICES

    st = sub.add_parser("stats", help="motion statistics of a dataset (speeds, accelerations) next to the paper's")
    st.add_argument("dataset", help="dataset folder written by 'synth generate' (reads each scene_extra.h5)")
    st.add_argument("--split", default="test", help="dataset split folder (default test)")
    add_scenes_option(st, what="scenes to pool")
    st.add_argument("--out", help="also write everything (pooled, per scene, reference, ratios) to this JSON file")
    st.add_argument("--reference", choices=REFERENCE_CHOICES, default="auto",
                    help="paper-generator numbers to compare with (default auto: dynamic when objects move)")
    st.set_defaults(func=cmd_stats)


def _add_view(sub: argparse._SubParsersAction) -> None:
    vw = sub.add_parser("view", help="log a scene to a rerun recording (.rrd): camera, images, masks, GT meshes")
    from poseview.recording import add_view_options

    vw.add_argument("dataset", help="BOP dataset folder")
    add_view_options(vw)
    vw.set_defaults(func=cmd_view)


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="synth", description=DESCRIPTION)
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_add_generate, _add_validate, _add_configs, _add_build_assets, _add_measure, _add_measure_report,
                _add_wrong_report, _add_stats, _add_view):  # the subcommands, in --help order
        add(sub)
    add_common_options(p)
    return p


def main(argv: list[str] | None = None) -> int:
    return run_cli("synth", build_parser(), argv, lambda args: check_options(args, _OPTION_RANGES) or args.func(args),
                   interrupted="interrupted: finished scenes are kept; rerun the same command to resume")


if __name__ == "__main__":
    sys.exit(main())
