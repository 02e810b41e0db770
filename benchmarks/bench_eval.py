"""Benchmark of ``tracker eval``: time to score SynthHOPEDynamic-sized scenes with VSD, MSSD and MSPD.

Synthesises its own dataset (unless ``--dataset`` is given): 640x480, 351 frames per scene, 7 objects per frame
with HOPE-like sizes (boxes and cans, ~2-3k vertices each, cans with a continuous symmetry + a flip), scene depth
rendered with the evaluation's renderer, and a results file with 2 estimates per object and frame (a near-GT one
and a worse lower-score one). Prints a Markdown table.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_eval.py [--scenes 2] [--frames 351] [--workers 2]
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from posebop.images import depth_to_png, write_png
from posebop.models import ModelInfo, write_models_info
from posebop.results import Estimate, write_results
from posebop.scene import (
    CameraFrame,
    CameraIntrinsics,
    GtInfo,
    GtPose,
    write_camera_json,
    write_scene_camera,
    write_scene_gt,
    write_scene_gt_info,
)


def hope_like_models(n: int) -> dict[int, tuple[trimesh.Trimesh, dict]]:
    """Boxes (cereal-box-like) and cylinders (cans), subdivided to a few thousand vertices; metres."""
    rng = np.random.default_rng(1)
    out = {}
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    for k in range(1, n + 1):
        if k % 3 == 0:
            m = trimesh.creation.cylinder(radius=rng.uniform(0.03, 0.045), height=rng.uniform(0.07, 0.12),
                                          sections=48)
            sym = {"cont": [(np.array([0.0, 0.0, 1.0]), np.zeros(3))], "disc": [flip]}
        else:
            m = trimesh.creation.box(rng.uniform([0.05, 0.03, 0.08], [0.12, 0.07, 0.2]))
            sym = {"disc": [np.diag([-1.0, -1.0, 1.0, 1.0])]} if k % 3 == 1 else {}
        while len(m.vertices) < 2000:
            m = m.subdivide()
        out[k] = (m, sym)
    return out


def _rot(rng, scale=None):
    if scale is None:
        q = rng.normal(size=4)
        return trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
    w = rng.normal(size=3) * scale
    return trimesh.transformations.rotation_matrix(np.linalg.norm(w), w)[:3, :3]


def make_dataset(root: Path, n_scenes: int, n_frames: int, n_obj: int, width: int, height: int) -> list[Estimate]:
    from poserender.alone import ModelDepthRenderer, RenderMesh

    rng = np.random.default_rng(0)
    models = hope_like_models(n_obj)
    (root / "models").mkdir(parents=True)
    infos = {}
    for o, (m, sym) in models.items():
        mm = m.copy()
        mm.apply_scale(1000.0)
        mm.export(root / "models" / f"obj_{o:06d}.ply", file_type="ply")
        v = np.asarray(m.vertices)
        lo, hi = v.min(0), v.max(0)
        infos[o] = ModelInfo(o, float(np.linalg.norm(hi - lo)), lo, hi - lo, tuple(sym.get("disc", ())),
                             tuple(sym.get("cont", ())))
    write_models_info(root / "models" / "models_info.json", infos)
    s = width / 640.0
    K = np.array([[614.193 * s, 0, 326.268 * s], [0, 614.193 * s, 238.851 * s], [0, 0, 1]])
    write_camera_json(root / "camera.json", CameraIntrinsics(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], 0.1))
    ren = ModelDepthRenderer({o: RenderMesh(np.asarray(m.vertices), np.asarray(m.faces)) for o, (m, _) in
                              models.items()}, width, height)
    ests = []
    grid = [(x, y) for y in (-0.08, 0.08) for x in (-0.2, -0.1, 0.0, 0.1, 0.2)][:n_obj]
    for sid in range(1, n_scenes + 1):
        sdir = root / "test" / f"{sid:06d}"
        (sdir / "depth").mkdir(parents=True)
        R0 = [_rot(rng) for _ in range(n_obj)]
        gt, cams, info = {}, {}, {}
        for im in range(n_frames):
            ph = 2 * math.pi * im / n_frames
            insts = []
            for k, o in enumerate(sorted(models)):
                T = np.eye(4)
                T[:3, :3] = R0[k] @ trimesh.transformations.rotation_matrix(
                    ph + k, [0, 0, 1])[:3, :3]
                T[:3, 3] = [grid[k][0] + 0.02 * math.sin(ph), grid[k][1], 0.75 + 0.05 * math.cos(ph + k)]
                insts.append(GtPose(o, T))
            depth = ren.render_scene([(g.obj_id, g.T_co) for g in insts], K)
            write_png(sdir / "depth" / f"{im:06d}.png", depth_to_png(depth, 0.1))
            gt[im] = insts
            info[im] = [GtInfo((0, 0, 0, 0), (0, 0, 0, 0), 1, 1, 1, 1.0) for _ in insts]
            cams[im] = CameraFrame(K, 0.1)
            for g in insts:
                for score, rs, ts in ((0.9, 0.03, 0.004), (0.3, 0.15, 0.03)):
                    T = g.T_co.copy()
                    T[:3, :3] = T[:3, :3] @ _rot(rng, rs)
                    T[:3, 3] += rng.normal(size=3) * ts
                    ests.append(Estimate(sid, im, g.obj_id, score, T, 0.05))
        write_scene_gt(sdir / "scene_gt.json", gt)
        write_scene_camera(sdir / "scene_camera.json", cams)
        write_scene_gt_info(sdir / "scene_gt_info.json", info)
    ren.close()
    return ests


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--frames", type=int, default=351)
    ap.add_argument("--objects", type=int, default=7)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="write the synthetic dataset here and keep it")
    args = ap.parse_args(argv)

    from poseeval.scoring import EvalSettings, evaluate

    tmp = Path(tempfile.mkdtemp(prefix="bench_eval_")) if args.keep is None else args.keep
    try:
        t0 = time.perf_counter()
        ests = make_dataset(tmp, args.scenes, args.frames, args.objects, args.width, args.height)
        csv = tmp / "bench_synth-test.csv"
        write_results(csv, ests)
        t_gen = time.perf_counter() - t0
        rows = []
        for metrics in (("mssd",), ("mspd",), ("vsd",), ("vsd", "mssd", "mspd")):
            t0 = time.perf_counter()
            res = evaluate(tmp, [csv], EvalSettings(metrics=metrics, scene_ids=(1,), workers=1))[0]
            dt = time.perf_counter() - t0
            rows.append((f"1 scene, {'+'.join(metrics)}, 1 process", dt, res.summary()["AR"],
                         res.summary()["precision"]))
        if args.scenes > 1 and args.workers > 1:
            t0 = time.perf_counter()
            res = evaluate(tmp, [csv], EvalSettings(workers=args.workers))[0]
            dt = time.perf_counter() - t0
            rows.append((f"{args.scenes} scenes, all metrics, {args.workers} workers", dt, res.summary()["AR"],
                         res.summary()["precision"]))
            per_scene = dt / args.scenes
            if args.scenes != 10:
                rows.append((f"projected 10 scenes ({args.workers} workers)", per_scene * 10, float("nan"),
                             float("nan")))
        n_est = sum(1 for e in ests if e.scene_id == 1)
        print(f"\nDataset: {args.scenes} scene(s) x {args.frames} frames x {args.objects} objects, "
              f"{args.width}x{args.height}, {n_est} estimates per scene (generated in {t_gen:.1f} s)\n")
        print("| case | seconds | AR | precision |")
        print("|---|---|---|---|")
        for name, dt, ar, apv in rows:
            fmt = (lambda x: "-" if math.isnan(x) else f"{x:.3f}")  # noqa: E731
            print(f"| {name} | {dt:.1f} | {fmt(ar)} | {fmt(apv)} |")
    finally:
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
