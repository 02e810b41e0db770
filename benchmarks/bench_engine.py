"""The same dataset generated with the local pool and with Ray (a local instance of ``--workers`` CPUs), the
per-task overheads, and a projection of both to a cluster.

Measured, each ``--repeats`` times (medians reported): generation wall time and frames/s of ``--scenes`` scenes of
synth_hope_static (640x480, its 5-10 objects) with ``--engine local`` and ``--engine ray`` (the two datasets are
compared byte for byte); Ray's start-up (``ray.init`` of a local instance); the first task on a fresh worker (the
process start and imports) and the model loading a worker does once; the scheduling round trip of an empty task;
the single-process cost of a frame; the bytes written per frame.

Projected from those numbers (not measured on a cluster): frames/s and hours for ``--project-scenes`` x
``--project-frames`` on N nodes of K cores, and the shared filesystem write rate that needs (bytes per frame x
frames/s), the point where adding nodes stops helping.

    LP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_engine.py [--scenes 8] [--frames 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import filecmp
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

from poserender.backend import select_backend  # noqa: E402

BACKEND = select_backend()

from synth.bundled import bundled_config  # noqa: E402
from synth.config import load_config  # noqa: E402
from synth.generate import generate_dataset, load_scene_models, render_scene  # noqa: E402
from synth.plan import plan_scene  # noqa: E402


def _noop(x: int) -> int:
    return x


def _process_start() -> float:
    """What a fresh worker process pays before its first scene: Python start and the generator's imports (s)."""
    import subprocess
    import sys

    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import synth.generate, poserender.renderer"], check=True)
    return time.perf_counter() - t


def _model_load(cfg) -> float:
    t = time.perf_counter()
    load_scene_models(cfg)
    return time.perf_counter() - t


def _same(a: Path, b: Path) -> bool:
    files = sorted(str(p.relative_to(a)) for p in a.rglob("*") if p.is_file())
    if files != sorted(str(p.relative_to(b)) for p in b.rglob("*") if p.is_file()):
        return False
    _, mismatch, errors = filecmp.cmpfiles(a, b, files, shallow=False)
    return not mismatch and not errors


def _dataset_bytes(root: Path) -> tuple[int, int]:
    """(bytes, files) of the scenes' files."""
    files = [p for p in (root / "test").rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files), len(files)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--project-scenes", type=int, default=10_000)
    ap.add_argument("--project-frames", type=int, default=351)
    ap.add_argument("--cores-per-node", type=int, default=32)
    ap.add_argument("--fs-gbps", type=float, default=1.0,
                    help="write rate of the shared filesystem for the capped columns (GB/s; default 1: a 10 GbE NFS)")
    args = ap.parse_args()

    import ray

    from posecore.engine import RayEngine

    cfg = load_config(bundled_config("synth_hope_static"), [f"scenes={args.scenes}", f"scene.frames={args.frames}"])
    frames = args.scenes * args.frames
    rows: dict[str, list[float]] = {k: [] for k in ("local_s", "ray_s", "ray_init_s", "first_task_s", "noop_ms",
                                                    "noop_per_s")}
    identical = True
    bytes_per_frame = files_per_frame = 0.0
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
            t = time.perf_counter()
            generate_dataset(cfg, Path(tmp) / "local", workers=args.workers, progress=False)
            rows["local_s"].append(time.perf_counter() - t)

            t = time.perf_counter()
            engine = RayEngine(args.workers)
            rows["ray_init_s"].append(time.perf_counter() - t)
            try:
                t = time.perf_counter()
                generate_dataset(cfg, Path(tmp) / "ray", progress=False, engine=engine)
                rows["ray_s"].append(time.perf_counter() - t)
                noop = ray.remote(num_cpus=1)(_noop)
                ray.get(noop.remote(0))
                trips = []
                for i in range(30):  # one at a time: the round trip a task pays on top of its work
                    t = time.perf_counter()
                    ray.get(noop.remote(i))
                    trips.append(time.perf_counter() - t)
                rows["noop_ms"].append(statistics.median(trips) * 1e3)
                t = time.perf_counter()
                ray.get([noop.remote(i) for i in range(500)])  # many in flight: the scheduling rate
                rows["noop_per_s"].append(500 / (time.perf_counter() - t))
            finally:
                engine.close()
            identical &= _same(Path(tmp) / "local", Path(tmp) / "ray")
            rows["first_task_s"].append(_process_start())
            size, count = _dataset_bytes(Path(tmp) / "local")
            bytes_per_frame, files_per_frame = size / frames, count / frames

    models = load_scene_models(cfg)
    model_load_s = statistics.median(_model_load(cfg) for _ in range(3))
    per_frame = []
    with tempfile.TemporaryDirectory() as tmp:
        for sid in range(min(args.repeats, args.scenes)):
            plan = plan_scene(cfg, sid, models)
            t = time.perf_counter()
            render_scene(cfg, plan, models, Path(tmp) / str(sid))
            per_frame.append((time.perf_counter() - t) / args.frames)
    frame_s = statistics.median(per_frame)

    med = {k: statistics.median(v) for k, v in rows.items()}
    local_fps, ray_fps = frames / med["local_s"], frames / med["ray_s"]
    print(f"backend {BACKEND}, {os.cpu_count()} cores, --workers {args.workers}, {args.scenes} scenes x "
          f"{args.frames} frames of synth_hope_static (640x480), median of {args.repeats}; "
          f"datasets identical: {identical}")
    print("per repeat (s): " + "; ".join(f"{k} " + " ".join(f"{x:.1f}" for x in rows[k])
                                         for k in ("local_s", "ray_s", "ray_init_s")))
    print()
    print("| what | value |")
    print("|---|---|")
    print(f"| local pool: {frames} frames, wall (pool start included) | {med['local_s']:.1f} s = "
          f"{local_fps:.1f} frames/s |")
    print(f"| Ray: the same frames, wall (instance up, workers cold) | {med['ray_s']:.1f} s = {ray_fps:.1f} frames/s "
          f"({ray_fps / local_fps:.2f} x local) |")
    print(f"| Ray start-up (ray.init of a local instance) | {med['ray_init_s']:.1f} s |")
    print(f"| a fresh worker process: Python start and imports | {med['first_task_s']:.2f} s |")
    print(f"| model loading, once per worker (28 HOPE stand-ins) | {model_load_s:.2f} s |")
    print(f"| empty task round trip (scheduling) | {med['noop_ms']:.1f} ms |")
    print(f"| empty tasks in flight, scheduling rate | {med['noop_per_s']:.0f} tasks/s |")
    print(f"| one frame, one process (render + ground truth + PNGs) | {frame_s * 1e3:.0f} ms = "
          f"{1 / frame_s:.1f} frames/s per core |")
    print(f"| written per frame | {bytes_per_frame / 1e6:.3f} MB in {files_per_frame:.1f} files |")

    # Projection: each core renders scenes back to back; a scene costs F frames plus one task round trip, each
    # worker pays its start and model load once, and the last wave of scenes may leave cores idle.
    S, F, K = args.project_scenes, args.project_frames, args.cores_per_node
    scene_s = F * frame_s + med["noop_ms"] / 1e3
    once_s = med["first_task_s"] + model_load_s + med["ray_init_s"]
    print()
    print(f"Projection for {S} scenes x {F} frames on N nodes of {K} cores (one task per core; per core "
          f"{1 / frame_s:.1f} frames/s as measured here, {scene_s:.1f} s a scene; {once_s:.1f} s start-up, "
          f"model load and first task once):")
    print()
    cap = args.fs_gbps * 1e9 / bytes_per_frame  # frames/s the filesystem takes
    print(f"| N nodes | cores | frames/s | hours | filesystem write rate needed | with a {args.fs_gbps:g} GB/s "
          "filesystem: frames/s | hours |")
    print("|---|---|---|---|---|---|---|")
    for n in (1, 10, 100):
        cores = n * K
        waves = math.ceil(S / cores)
        hours = (once_s + waves * scene_s) / 3600
        fps = S * F / (hours * 3600)
        capped = min(fps, cap)
        print(f"| {n} | {cores} | {fps:,.0f} | {hours:.2f} | {fps * bytes_per_frame / 1e6:,.0f} MB/s | "
              f"{capped:,.0f} | {S * F / capped / 3600:.2f} |")
    print()
    for bw in (0.1e9, 1e9, 10e9):
        fps_max = bw / bytes_per_frame
        print(f"a shared filesystem taking {bw / 1e9:g} GB/s of writes caps generation at {fps_max:,.0f} frames/s "
              f"= {fps_max * frame_s:,.0f} cores ({fps_max * frame_s / K:,.1f} nodes of {K}), "
              f"{fps_max * files_per_frame:,.0f} file creations/s")


if __name__ == "__main__":
    main()
