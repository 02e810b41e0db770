"""CPU time per image of the RGB-D method (``estimate run --method rgbd``) against the RGB method on the same
frames, in one run.

    python benchmarks/bench_rgbd.py DATASET --templates TPL.npz [--frames 12] [--scene 5]

Every k-th frame of one scene, once with ``RgbEstimator`` (the same-run baseline) and once with ``RgbdEstimator``
(the same RGB stage plus ICP, the depth check and the depth hypotheses); median CPU and wall seconds per image and
detections per image. One process, LP_NUM_THREADS=1.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("LP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--templates", required=True)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--scene", type=int, default=5)
    args = ap.parse_args()
    from posebop.images import read_depth, read_rgb
    from posebop.layout import DatasetLayout
    from posebop.scene import read_camera_json, read_scene_camera
    from poseestimate.rgb import RgbEstimator
    from poseestimate.rgbd import RgbdEstimator
    from poseestimate.templates import load_templates
    from poserender.library import load_models

    layout = DatasetLayout(args.dataset)
    cam = read_camera_json(layout.camera_json)
    cams = read_scene_camera(layout.scene_file(args.scene, "scene_camera.json"))
    ids = sorted(cams)[::max(1, len(cams) // args.frames)][:args.frames]
    frames = [(read_rgb(layout.scene_file(args.scene, f"rgb/{i:06d}.png")),
               read_depth(layout.scene_file(args.scene, f"depth/{i:06d}.png"), cams[i].depth_scale)) for i in ids]
    tpl = load_templates(args.templates)
    models = load_models(layout.models_dir, tpl.obj_ids.tolist())
    print(f"{len(frames)} frames of scene {args.scene}; {os.cpu_count()} cores; "
          f"load average {os.getloadavg()[0]:.1f}")
    for name, cls in (("sift (baseline)", RgbEstimator), ("rgbd", RgbdEstimator)):
        est = cls(tpl, models, cam.K, cam.width, cam.height)
        wall, cpu, dets = [], [], 0
        for rgb, depth in frames:
            t, c = time.perf_counter(), time.process_time()
            dets += len(est.estimate(rgb, depth) if cls is RgbdEstimator else est.estimate(rgb))
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        est.close()
        print(f"{name}: CPU median {np.median(cpu):.3f} s/image (mean {np.mean(cpu):.3f}), wall median "
              f"{np.median(wall):.3f} s, {dets / len(frames):.2f} detections/image")


if __name__ == "__main__":
    main()
