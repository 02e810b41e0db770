"""Time per image of the RGB estimator (``estimate run --method sift``) and where it goes.

    python benchmarks/bench_estimate.py DATASET --templates TPL.npz [--frames 30] [--scene 0]

Runs the estimator on every k-th frame of one scene, once without the render-and-compare refinement (the same-run
baseline) and once with the defaults, and prints the median seconds per image and per detection of each, then the
profile of the default run grouped by stage (SIFT, matching, PnP, rendering). One process, LP_NUM_THREADS=1.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

os.environ.setdefault("LP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

STAGES = {"detectAndCompute": "SIFT (frame + renders)", "knnSearch": "matching (FLANN + refinement BF)",
          "knnMatch": "matching (FLANN + refinement BF)",
          "solvePnPRansac": "PnP-RANSAC", "solvePnPRefineLM": "PnP LM", "mjr_render": "rendering (refinement)",
          "mjr_readPixels": "rendering (refinement)", "fillConvexPoly": "visibility masks"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--templates", required=True)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--scene", type=int, default=0)
    args = ap.parse_args()
    from posebop.images import read_rgb
    from posebop.layout import DatasetLayout
    from posebop.scene import read_camera_json, read_scene_camera
    from poseestimate.rgb import RgbEstimator, RgbSettings
    from poseestimate.templates import load_templates
    from poserender.library import load_models

    layout = DatasetLayout(args.dataset)
    cam = read_camera_json(layout.camera_json)
    ids = sorted(read_scene_camera(layout.scene_file(args.scene, "scene_camera.json")))
    step = max(1, len(ids) // args.frames)
    images = [read_rgb(layout.scene_file(args.scene, f"rgb/{i:06d}.png")) for i in ids[::step][:args.frames]]
    t0 = time.perf_counter()
    tpl = load_templates(args.templates)
    models = load_models(layout.models_dir, tpl.obj_ids.tolist())
    print(f"{len(tpl.desc)} template features of {len(tpl.obj_ids)} models; {len(images)} frames of scene "
          f"{args.scene}; {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f}")
    for name, settings in (("no refinement (baseline)", RgbSettings(refine_iters=0)), ("default", RgbSettings())):
        t1 = time.perf_counter()
        est = RgbEstimator(tpl, models, cam.K, cam.width, cam.height, settings)
        setup = time.perf_counter() - t1 + (t1 - t0 if name.startswith("no") else 0.0)
        prof = cProfile.Profile()
        times, cpu, dets = [], [], 0
        for im in images:
            prof.enable()
            t, c = time.perf_counter(), time.process_time()
            n = len(est.estimate(im))
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            prof.disable()
            dets += n
        est.close()
        total = sum(times)
        print(f"{name}: median {np.median(times):.3f} s/image (mean {np.mean(times):.3f}, max {np.max(times):.3f}), "
              f"{total / max(dets, 1):.3f} s per detection, {dets / len(images):.2f} detections/image, "
              f"set-up {setup:.1f} s; CPU time median {np.median(cpu):.3f} s/image (what a shared machine's "
              "load does not inflate)")
    stats = pstats.Stats(prof)
    by_stage: dict[str, float] = {}
    for (_, _, fn), (_, _, tottime, _, _) in stats.stats.items():
        for key, stage in STAGES.items():
            if key in fn:
                by_stage[stage] = by_stage.get(stage, 0.0) + tottime
    print("where the default run's time goes (share of its total):")
    for stage, t in sorted(by_stage.items(), key=lambda kv: -kv[1]):
        print(f"  {stage}: {100 * t / total:.0f} %")
    print(f"  other (Python: ratio test, gating, hulls): {100 * (1 - sum(by_stage.values()) / total):.0f} %")


if __name__ == "__main__":
    main()
