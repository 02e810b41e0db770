"""Static pipeline speed: complete frames per second (RGB, depth, masks, gt_info written) vs a bare RGB render
of the same scene in the same run, at 640x480 with 10 objects; and the 2-worker dataset throughput.

    .venv/bin/python benchmarks/bench_render.py [--frames 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")

from render.backend import select_backend  # noqa: E402

BACKEND = select_backend()

from render.renderer import OffscreenRenderer  # noqa: E402
from synth.config import load_config  # noqa: E402
from synth.generate import generate_dataset, intrinsics_matrix, plan_scene, render_scene  # noqa: E402
from synth.objects.library import load_models  # noqa: E402
from synth.scene import BuiltScene, SceneSpec  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config(None, ["scene.objects.count=[10, 10]", f"scene.frames={args.frames}", "scenes=2"])
    models = load_models(None)
    plan = plan_scene(cfg, 0, models)
    W, H = cfg.scene.camera.intrinsics.width, cfg.scene.camera.intrinsics.height
    built = BuiltScene(SceneSpec([models[i] for i in plan.obj_ids], intrinsics_matrix(cfg), W, H))
    renderer = OffscreenRenderer(built.model, W, H)
    bare, full = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        for k in range(args.frames):
            built.set_poses(plan.T_wc[k], list(plan.T_wo[k]))
            renderer.render_rgb(built.data)
        bare.append(args.frames / (time.perf_counter() - t))
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            render_scene(cfg, plan, models, Path(tmp))
            full.append(args.frames / (time.perf_counter() - t))
    renderer.close()
    workers = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            rep = generate_dataset(cfg, Path(tmp) / "d", workers=2, progress=False)
            workers.append(rep.frames / rep.seconds)
    mb, mf, mw = statistics.median(bare), statistics.median(full), statistics.median(workers)
    print(f"backend {BACKEND}, {os.cpu_count()} cores, 640x480, 10 objects, {args.frames} frames, "
          f"median of {args.repeats}")
    print("| what | frames/s | ratio to bare RGB |")
    print("|---|---|---|")
    print(f"| bare RGB render, 1 process | {mb:.1f} | 1.00 |")
    print(f"| complete static pipeline, 1 process | {mf:.1f} | {mf / mb:.2f} |")
    print(f"| complete static pipeline, 2 workers x 1 scene each (dataset throughput) | {mw:.1f} | {mw / mb:.2f} |")


if __name__ == "__main__":
    main()
