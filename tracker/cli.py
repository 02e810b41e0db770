"""``tracker`` command line: thin wrappers over the library (``run``, ``replay``, ``fit-covariance``,
``presets``, ``viz``; ``eval`` when ``poseeval`` is installed). Parsing, printing and progress bars only."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from posebop.layout import DEFAULT_FPS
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
from tracker.config import MATCH_GATE_M, ConfigError, load_config, preset_description, preset_names

# Numeric options and their meaningful ranges, checked before any command runs: (lo, hi, lo excluded).
_OPTION_RANGES = {
    "fps": (0.0, None, True),
    "predict_hz": (0.0, None, True),
    "speed": (0.0, None, True),
    "max_frames": (0, None, False),
    "gate": (0.0, None, True),
    "trim": (0.0, None, True),
    "workers": (1, None, False),
    "tune_scenes": (1, None, False),
    "every": (1, None, False),
    "scene": (0, None, False),
    "scenes": (0, None, False),
    "score_scenes": (0, None, False),
    "seeds": (0, None, False),
    "downscale": (1, None, False),
}

DESCRIPTION = ("Track objects' 6D poses over time from a per-frame pose estimator's BOP results (a factor graph "
               "over a fixed horizon): offline on a dataset, in a real-time replay, and the tools around it "
               "(covariance fit, presets, overlays, evaluation).")


def _check_options(args: argparse.Namespace) -> None:
    """UserError naming the first numeric option outside its meaningful range (``_OPTION_RANGES``)."""
    check_options(args, _OPTION_RANGES)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, help="BOP dataset root")
    p.add_argument("--detections", type=Path, required=True, help="BOP results CSV or a folder of them")
    p.add_argument("--preset", default=None, help="preset name (see 'tracker presets'); with --config, the "
                                                  "config's values go over the preset's")
    p.add_argument("--config", type=Path, default=None,
                   help="tracker config YAML (e.g. results/tuned/*.yaml), over the preset or the defaults")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS,
                   help=f"frame rate when the estimates have no sidecar: t = im_id / fps (default {DEFAULT_FPS:g})")
    p.add_argument("--split", default="test", help="dataset split folder (default test)")
    add_scenes_option(p, what="scenes to track")


def _cmd_presets(args: argparse.Namespace) -> int:
    if args.show:
        from tracker.config import config_yaml

        print(config_yaml(load_config(preset=args.show), [f"{args.show}: {preset_description(args.show)}",
                                                           "resolved: the defaults with the preset's changes"],
                          full=True), end="")
        return 0
    for name in preset_names():
        cfg = load_config(preset=name)
        print(f"{name:34s} {preset_description(name)}")
        if args.verbose:
            print(f"{'':34s} method={cfg.method} motion={cfg.motion.model} horizon={cfg.graph.horizon} "
                  f"marginalize={cfg.graph.marginalize} tau_t={cfg.output.tau_t:g} tau_r={cfg.output.tau_r:g}")
    return 0


def _tracker_config(args: argparse.Namespace):
    if args.preset is None and args.config is None:
        raise UserError("give --preset NAME (see 'tracker presets') or --config FILE (or both)")
    return load_config(args.config, args.preset)


def _cmd_run(args: argparse.Namespace) -> int:
    from tracker.offline import run_dataset

    check_output_path(args.out, "--out")
    cfg = _tracker_config(args)
    with engine_from_args(args) as engine, progress_bar(args, "frames", "fr") as progress:
        s = run_dataset(args.dataset, args.detections, cfg, args.out, fps=args.fps, split=args.split,
                        scene_ids=args.scenes, progress=progress, engine=engine,
                        scene_instances=args.scene_instances)
    ut = np.asarray(s.update_times) * 1e3
    print(f"{s.frames} frames, {s.estimates_in} estimates in, {s.estimates_out} out -> {args.out} "
          f"(+ {Path(args.out).with_suffix('.h5')})")
    m = s.measurements
    if m is not None:
        src = "sidecar" if m.with_sidecar else "derived (no sidecar: n_px from the model projection)"
        other = f", {m.outside_scenes} of other scenes left out" if m.outside_scenes else ""
        skipped = f", {m.skipped_rows} skipped (reasons above)" if m.skipped_rows else ""
        print(f"input: {m.rows} rows, {m.used} used{skipped}{other}; n_px/t/T_wc: {src}")
    if ut.size:
        print(f"update: median {np.median(ut):.3f} ms, p99 {np.percentile(ut, 99):.3f} ms")
    for sid, st in s.stats.items():
        bad = {k: v for k, v in st.items() if k.startswith(("rejected", "repaired", "dropped", "graph"))}
        if bad:
            print(f"scene {sid}: {bad}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from posebop.layout import DatasetLayout
    from posebop.models import read_models_info
    from tracker.measurements import read_measurements
    from tracker.replay import replay

    cfg = _tracker_config(args)
    layout = DatasetLayout(args.dataset, args.split)
    infos = read_models_info(layout.models_dir / "models_info.json")
    by_scene, _ = read_measurements(args.dataset, args.detections, split=args.split, fps=args.fps,
                                    scene_ids=args.scenes)
    for sid, frames in by_scene.items():
        if args.max_frames:
            frames = frames[: args.max_frames]
        # a slow refresh: the bar's writes share the GIL with the 1 kHz predict thread being measured
        with progress_bar(args, f"scene {sid}", "fr", mininterval=1.0) as progress:
            r = replay(frames, cfg, infos, predict_hz=args.predict_hz, speed=args.speed,
                       in_process=args.in_process, progress=progress)
        mode = "in-process Tracker, predict in a thread" if r.in_process else "RealtimeTracker: worker process"
        print(f"scene {sid}: {r.frames} frames in {r.duration_s:.2f} s ({mode})")
        rows = [("update", r.update)]
        if not r.in_process:
            rows += [("update call", r.update_call), ("publish", r.publish)]
        rows += [("predict", r.predict), ("predict period", r.predict_period)]
        for name, st in rows:
            print(f"  {name:15s} n={st.n:7d} median {st.median * 1e6:9.1f} us  p99 {st.p99 * 1e6:9.1f} us  "
                  f"max {st.max * 1e6:9.1f} us")
        if r.dropped_updates:
            print(f"  dropped updates (worker behind): {r.dropped_updates}")
    return 0


def _cmd_fit_covariance(args: argparse.Namespace) -> int:
    from tracker.fit_covariance import fit_errors, matched_errors, plot_fit, write_covariance

    err = matched_errors(args.dataset, args.detections, split=args.split, gate_t=args.gate, scene_ids=args.scenes,
                         fps=args.fps)
    if len(err.n_px) < 10:
        raise ConfigError(f"{args.detections}: only {len(err.n_px)} detections match a GT instance within "
                          f"{args.gate} m; cannot fit")
    fit = fit_errors(err, trim=args.trim)
    write_covariance(args.out, fit, args.format)
    for name, f in (("xy", fit.xy), ("z", fit.z), ("rot", fit.rot)):
        unit = "rad" if name == "rot" else "m"
        print(f"{name:4s} a = {f.a:.4g} {unit}, b = {f.b:.4g} /px  ({f.n_inliers} of {f.n_total} components inliers)")
    print(f"{fit.matched} matched, {fit.unmatched} unmatched detections -> {args.out}")
    if args.plot:
        plot_fit(args.plot, err, fit)
        print(f"plot -> {args.plot}")
    return 0


def _cmd_viz(args: argparse.Namespace) -> int:
    from poseview.overlays import write_scene_overlays
    from poseview.recording import open_scene_view, read_scene_estimates

    # the same checks as 'tracker view': rows of another dataset are refused, skipped rows counted
    scene = open_scene_view(None, args.dataset, args.scene, args.split, args.fps)
    per_frame = read_scene_estimates(args.estimates, scene) if args.estimates else []
    tracked = read_scene_estimates(args.tracked, scene) if args.tracked else []
    h5 = args.h5
    if h5 is None and args.tracked is not None and Path(args.tracked).with_suffix(".h5").is_file():
        h5 = Path(args.tracked).with_suffix(".h5")
    if h5 is not None:  # read and checked (another dataset's run refused) before anything is drawn
        from tracker.view import check_track_file

        check_track_file(Path(h5), scene)
    with progress_bar(args, "frames", "fr") as progress:
        files = write_scene_overlays(args.dataset, args.scene, per_frame, tracked, args.out, split=args.split,
                                     every=args.every, video=not args.no_video, fps=args.fps, h5=h5,
                                     progress=progress)
    print(f"wrote {len(files)} files to {args.out}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from tracker.view import write_tracker_view

    with progress_bar(args, "frames", "fr") as progress:
        frames = write_tracker_view(args.dataset, args.scene, Path(args.out) if args.out else None,
                                    estimates=args.estimates, tracked=args.tracked, h5=args.h5, split=args.split,
                                    downscale=args.downscale, spawn=args.spawn, progress=progress)
    print(f"logged {frames} frames of scene {args.scene}" + (f" to {args.out}" if args.out else ""))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="tracker", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="track a BOP dataset's per-frame estimates offline")
    _add_common(p)
    p.add_argument("--out", type=Path, required=True, help="BOP results CSV to write (HDF5 goes next to it)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes, one scene each (default 1: this process; the same output but for 'time')")
    p.add_argument("--scene-instances", action="store_true",
                   help="output no more tracks of an object than the scene holds instances of it, as the dataset's "
                        "test_targets_bop19.json says (what BOP tells a method); objects not listed are not output")
    add_engine_options(p)
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("replay", help="replay a scene in real time: update at fps, predict at 1 kHz")
    _add_common(p)
    p.add_argument("--predict-hz", type=float, default=1000.0, help="predict calls per second (default 1000)")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1: real time)")
    p.add_argument("--max-frames", type=int, default=0, help="replay at most this many frames per scene (0: all)")
    p.add_argument("--in-process", action="store_true",
                   help="update and predict on one Tracker in this process (threads sharing the GIL) instead of "
                        "the RealtimeTracker's worker process and shared-memory snapshots")
    p.set_defaults(func=_cmd_replay)
    p = sub.add_parser("fit-covariance", help="fit sigma(n_px) = a exp(-b n_px) (xy, z, rotation) to an "
                                              "estimator's errors against GT")
    p.add_argument("dataset", type=Path, help="BOP dataset root with GT")
    p.add_argument("detections", type=Path, help="BOP results CSV (sidecar used when present) or a folder")
    p.add_argument("--out", type=Path, required=True, help="YAML of the covariance constants")
    p.add_argument("--plot", type=Path, default=None, help="PNG of the fit")
    p.add_argument("--format", choices=("covariance", "config"), default="covariance",
                   help="covariance: the constants as flat keys (default); config: under 'covariance:', a "
                        "tracker config for 'tracker run --config'")
    p.add_argument("--gate", type=float, default=MATCH_GATE_M, help="match gate on the translation distance (m)")
    p.add_argument("--trim", type=float, default=3.0, help="inliers: |error| < trim * sigma(n_px)")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS,
                   help=f"frame rate when the estimates have no sidecar: t = im_id / fps (default {DEFAULT_FPS:g})")
    p.add_argument("--split", default="test", help="dataset split folder (default test)")
    add_scenes_option(p, what="scenes to fit on")
    p.set_defaults(func=_cmd_fit_covariance)
    p = sub.add_parser("presets", help="list the parameter presets (each file holds what it changes from the "
                       "defaults)")
    p.add_argument("--show", metavar="NAME", help="print the preset's resolved config (every key) as YAML")
    p.set_defaults(func=_cmd_presets)
    p = sub.add_parser("viz", help="overlay per-frame (red) and tracked (green) estimates on a scene's frames")
    p.add_argument("dataset", type=Path, help="BOP dataset root")
    p.add_argument("--scene", type=int, default=0, help="the scene id to draw (default 0)")
    p.add_argument("--estimates", type=Path, help="per-frame estimates, BOP results CSV (drawn red)")
    p.add_argument("--tracked", type=Path, help="tracker output, BOP results CSV (drawn green)")
    p.add_argument("--h5", type=Path, help="tracker states HDF5: track ids on the outlines and the tracks not output "
                                          "(grey); default: the one next to --tracked, if any")
    p.add_argument("--out", type=Path, required=True, help="output folder for the PNGs and the MP4")
    p.add_argument("--every", type=int, default=30, help="save every n-th overlay as PNG (default 30)")
    p.add_argument("--no-video", action="store_true", help="no MP4 of all the frames")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS, help=f"frame rate of the MP4 (default {DEFAULT_FPS:g})")
    p.add_argument("--split", default="test", help="dataset split folder (default test)")
    p.set_defaults(func=_cmd_viz)
    from poseview.recording import add_view_options

    p = sub.add_parser("view", help="log a scene with estimates, tracker output and states to a rerun recording")
    p.add_argument("dataset", type=Path, help="BOP dataset root")
    add_view_options(p)
    p.add_argument("--estimates", type=Path, help="per-frame estimates, BOP results CSV (red)")
    p.add_argument("--tracked", type=Path, help="tracker output, BOP results CSV (green)")
    p.add_argument("--h5", type=Path, help="tracker states HDF5 (default: the one next to --tracked, if any)")
    p.set_defaults(func=_cmd_view)
    from poseeval import cli as eval_cli  # installed with the tracker (same wheel)

    eval_cli.add_parser(sub)
    add_common_options(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_cli("tracker", build_parser(), argv, lambda args: _check_options(args) or args.func(args))


if __name__ == "__main__":
    sys.exit(main())
