"""Generation speed at 640x480 with 10 objects: complete frames per second (RGB, depth, masks, gt_info written)
of the static and the dynamic pipeline (DMP motion, blur on 20 % of frames with 8 sub-frames, an occluder),
against a bare RGB render of the same static scene in the same run; and the 2-worker dataset throughput. The
one-process rows also give the process CPU time per frame (every thread: the GL rasteriser's, the PNG writers'),
which a loaded machine distorts less than frames/s.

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

from poserender.backend import select_backend  # noqa: E402

BACKEND = select_backend()

from poserender.renderer import OffscreenRenderer  # noqa: E402
from poserender.scene import BuiltScene, SceneSpec  # noqa: E402
from synth.bundled import bundled_config  # noqa: E402
from synth.config import load_config  # noqa: E402
from synth.generate import generate_dataset, intrinsics_matrix, load_scene_models, render_scene  # noqa: E402
from synth.plan import plan_scene  # noqa: E402


def _pipeline_fps(cfg, models, frames: int, cpu: list[float] | None = None) -> float:
    plan = plan_scene(cfg, 0, models)
    with tempfile.TemporaryDirectory() as tmp:
        t, c = time.perf_counter(), time.process_time()
        render_scene(cfg, plan, models, Path(tmp))
        if cpu is not None:
            cpu.append((time.process_time() - c) / frames)
        return frames / (time.perf_counter() - t)


def _dataset_fps(cfg) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        rep = generate_dataset(cfg, Path(tmp) / "d", workers=2, progress=False)
        return rep.frames / rep.seconds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-datasets", action="store_true", help="only the one-process rows")
    args = ap.parse_args()
    common = ["scene.objects.count=[10, 10]", f"scene.frames={args.frames}", "scenes=2"]
    static = load_config(bundled_config("synth_hope_static"), common)
    dynamic = load_config(bundled_config("synth_hope_dynamic"), common)
    models = load_scene_models(static)
    plan = plan_scene(static, 0, models)
    W, H = static.scene.camera.intrinsics.width, static.scene.camera.intrinsics.height
    built = BuiltScene(SceneSpec([models[i] for i in plan.obj_ids], intrinsics_matrix(static), W, H))
    renderer = OffscreenRenderer(built.model, W, H)
    rows: dict[str, list[float]] = {k: [] for k in ("bare", "static", "dynamic", "static2", "dynamic2")}
    cpu: dict[str, list[float]] = {k: [] for k in ("bare", "static", "dynamic")}  # process CPU s per frame
    for _ in range(args.repeats):
        t, c = time.perf_counter(), time.process_time()
        for k in range(args.frames):
            built.set_poses(plan.T_wc[k], list(plan.T_wo[k]))
            renderer.render_rgb(built.data)
        rows["bare"].append(args.frames / (time.perf_counter() - t))
        cpu["bare"].append((time.process_time() - c) / args.frames)
        rows["static"].append(_pipeline_fps(static, models, args.frames, cpu["static"]))
        rows["dynamic"].append(_pipeline_fps(dynamic, models, args.frames, cpu["dynamic"]))
        if not args.skip_datasets:
            rows["static2"].append(_dataset_fps(static))
            rows["dynamic2"].append(_dataset_fps(dynamic))
    renderer.close()
    med = {k: statistics.median(v) for k, v in rows.items() if v}
    print(f"backend {BACKEND}, {os.cpu_count()} cores, 640x480, 10 objects, {args.frames} frames per scene, "
          f"median of {args.repeats}")
    print("| what | frames/s | ratio to bare RGB | ratio to static | process CPU per frame (ms) | "
          "CPU ratio bare / this |")
    print("|---|---|---|---|---|---|")
    for key, label in (("bare", "bare RGB render, 1 process"), ("static", "static pipeline, 1 process"),
                       ("dynamic", "dynamic pipeline (blur 20 % x 8, occluder), 1 process"),
                       ("static2", "static dataset, 2 workers"), ("dynamic2", "dynamic dataset, 2 workers")):
        if key not in med:
            continue
        base = med["static2"] if key.endswith("2") else med["static"]
        ratio = "" if key == "bare" else f"{med[key] / base:.2f}"
        c = statistics.median(cpu[key]) if key in cpu else None
        cpu_cols = "| |" if c is None else f"| {c * 1e3:.1f} | {statistics.median(cpu['bare']) / c:.2f} |"
        print(f"| {label} | {med[key]:.1f} | {med[key] / med['bare']:.2f} | {ratio} {cpu_cols}")


if __name__ == "__main__":
    main()
