"""``estimate``: per-frame 6D pose estimates computed from a dataset's rendered RGB images, with no network weights.

    estimate build-templates MODELS_DIR [--templates PATH]     # SIFT template views of every model (cached)
    estimate run DATASET --method sift|rgbd --out DIR          # BOP results CSV + sidecar, as 'synth measure'
"""

from __future__ import annotations

import argparse
from pathlib import Path

from posecore.cli import (
    ArgumentParser,
    add_common_options,
    add_engine_options,
    add_scenes_option,
    check_output_path,
    engine_from_args,
    progress_bar,
    run_cli,
)

_TEMPLATES_HELP = ("template set file (.npz); default: the user cache ($XDG_CACHE_HOME/temporal-pose/templates, one "
                   "file per models fingerprint). Built when missing; one built for other models is refused")


def cmd_build_templates(args: argparse.Namespace) -> int:
    from poseestimate.dataset import resolve_templates
    from poseestimate.templates import TemplateSettings, load_templates

    settings = TemplateSettings(views=args.views, span_px=args.span_px, distance_m=(0.25, args.max_distance))
    if args.templates:
        check_output_path(Path(args.templates))
    with engine_from_args(args) as engine, progress_bar(args, "models", "obj") as progress:
        path = resolve_templates(Path(args.models_dir), Path(args.templates) if args.templates else None,
                                 args.rebuild, settings, progress, engine=engine)
    ts = load_templates(path)
    print(f"{path}: {len(ts.desc)} features of {len(ts.obj_ids)} models x {settings.views} views "
          f"(fingerprint {ts.fingerprint[:12]})")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from poseestimate.dataset import estimate_dataset

    check_output_path(Path(args.out), folder=True)
    with engine_from_args(args) as engine, progress_bar(args, "frames", "fr") as progress:
        report = estimate_dataset(Path(args.dataset), Path(args.out), method=args.method,
                                  templates=Path(args.templates) if args.templates else None,
                                  rebuild_templates=args.rebuild_templates, split=args.split, scene_ids=args.scenes,
                                  dataset_name=args.name, workers=args.workers, progress=progress,
                                  engine=engine)
    print(report)
    return 0


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="estimate", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build-templates", help="render every model at known poses and cache their SIFT features")
    b.add_argument("models_dir", help="BOP models folder with textured PLYs (e.g. DATASET/models)")
    b.add_argument("--templates", help=_TEMPLATES_HELP)
    b.add_argument("--views", type=int, default=160, help="template views per model (default 160)")
    b.add_argument("--span-px", type=float, default=180.0,
                   help="template views at the distance where the model's diameter spans this many pixels "
                        "(default 180: objects ~0.5 m from the camera; ~80 for ~1 m)")
    b.add_argument("--max-distance", type=float, default=0.8, help="but at most this far, m (default 0.8)")
    b.add_argument("--rebuild", action="store_true", help="rebuild even when a matching template set exists")
    b.add_argument("--workers", type=int, default=1, help="processes, one model each (default 1)")
    add_engine_options(b)
    b.set_defaults(func=cmd_build_templates)
    r = sub.add_parser("run", help="estimate poses in every image of a dataset -> BOP results CSV + sidecar")
    r.add_argument("dataset", help="BOP dataset folder (camera.json, models/, SPLIT/SCENE/rgb + scene_camera.json)")
    r.add_argument("--method", choices=("sift", "rgbd"), default="sift",
                   help="sift: SIFT template matching + PnP-RANSAC + render-and-compare refinement (RGB only); "
                        "rgbd: sift's poses refined by ICP on the depth images and checked against them, plus "
                        "depth-based hypotheses for the objects the features miss (needs depth/ and depth_scale)")
    r.add_argument("--out", required=True, help="output folder for METHOD_DATASET-SPLIT.csv and its sidecar")
    r.add_argument("--templates", help=_TEMPLATES_HELP)
    r.add_argument("--rebuild-templates", action="store_true", help="rebuild the template set first")
    r.add_argument("--split", default="test", help="dataset split folder (default test)")
    r.add_argument("--name", help="dataset name in the CSV file name (default: the folder name)")
    r.add_argument("--workers", type=int, default=1, help="processes, one scene each (default 1)")
    add_engine_options(r)
    add_scenes_option(r, what="scenes to estimate")
    r.set_defaults(func=cmd_run)
    add_common_options(p)
    return p


def main(argv: list[str] | None = None) -> int:
    def command(args: argparse.Namespace) -> int:
        from posecore.cli import check_options

        check_options(args, {"views": (4, 100000, False), "workers": (1, 1024, False), "span_px": (0, 10000, True),
                             "max_distance": (0.25, 100, False)})
        return args.func(args)

    return run_cli("estimate", build_parser(), argv, command)
