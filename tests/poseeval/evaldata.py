"""Tiny BOP datasets for the evaluation tests (and the benchmark): primitive models in mm, GT poses, depth PNGs
rendered with the evaluation's own depth renderer (all GT objects of an image together)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from posebop.images import depth_to_png, write_png
from posebop.models import ModelInfo, write_models_info
from posebop.results import Estimate
from posebop.scene import (
    CameraFrame,
    CameraIntrinsics,
    GtInfo,
    GtPose,
    targets_from_gt,
    write_camera_json,
    write_scene_camera,
    write_scene_gt,
    write_scene_gt_info,
    write_targets,
)


def primitive_models() -> dict[int, tuple[trimesh.Trimesh, dict]]:
    """obj 1: asymmetric box (no symmetries declared), obj 2: cylinder (continuous z symmetry),
    obj 3: box with a discrete 180 deg z symmetry, obj 4: small box never placed in a scene. Metres."""
    box1 = trimesh.creation.box([0.06, 0.04, 0.03])
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.06, sections=32)
    box3 = trimesh.creation.box([0.05, 0.03, 0.02])
    box4 = trimesh.creation.box([0.02, 0.02, 0.02])
    S = np.diag([-1.0, -1.0, 1.0, 1.0])
    return {1: (box1, {}), 2: (cyl, {"cont": [(np.array([0.0, 0.0, 1.0]), np.zeros(3))]}),
            3: (box3, {"disc": [S]}), 4: (box4, {})}


def _diameter(v: np.ndarray) -> float:
    d = v[:, None, :] - v[None, :, :]
    return float(np.sqrt((d ** 2).sum(-1)).max())


def write_models(root: Path, models: dict[int, tuple[trimesh.Trimesh, dict]]) -> dict[int, ModelInfo]:
    mdir = Path(root) / "models"
    mdir.mkdir(parents=True, exist_ok=True)
    infos = {}
    for obj_id, (mesh, sym) in models.items():
        mm = mesh.copy()
        mm.apply_scale(1000.0)
        mm.export(mdir / f"obj_{obj_id:06d}.ply", file_type="ply")
        v = np.asarray(mesh.vertices)
        lo, hi = v.min(0), v.max(0)
        infos[obj_id] = ModelInfo(obj_id, _diameter(v), lo, hi - lo, tuple(sym.get("disc", ())),
                                  tuple(sym.get("cont", ())))
    write_models_info(mdir / "models_info.json", infos)
    return infos


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return trimesh.transformations.quaternion_matrix(q)[:3, :3]


def make_dataset(root: Path, n_scenes: int = 2, n_images: int = 3, width: int = 160, height: int = 120,
                 seed: int = 0, obj_ids: tuple[int, ...] = (1, 2, 3),
                 scene_objs: dict[int, tuple[int, ...]] | None = None) -> dict:
    """Write a BOP dataset under ``root``; returns ``{"gt": {scene: {im: [GtPose]}}, "K": K, "infos": ...}``.
    Objects sit side by side at ~0.45 m so that they never occlude each other much. ``scene_objs`` overrides
    ``obj_ids`` per scene."""
    from poserender.alone import ModelDepthRenderer, RenderMesh

    root = Path(root)
    rng = np.random.default_rng(seed)
    models = primitive_models()
    infos = write_models(root, models)
    s = width / 640.0
    K = np.array([[614.193 * s, 0, (326.268 + 0.5) * s - 0.5], [0, 614.193 * s, (238.851 + 0.5) * s - 0.5],
                  [0, 0, 1]])
    write_camera_json(root / "camera.json", CameraIntrinsics(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], 0.1))
    ren = ModelDepthRenderer({o: RenderMesh(np.asarray(m.vertices), np.asarray(m.faces))
                              for o, (m, _) in models.items()}, width, height)
    all_gt, targets = {}, []
    for sid in range(1, n_scenes + 1):
        objs_here = (scene_objs or {}).get(sid, obj_ids)
        xs = np.linspace(-0.09, 0.09, len(objs_here))
        sdir = root / "test" / f"{sid:06d}"
        (sdir / "depth").mkdir(parents=True, exist_ok=True)
        gt, cams, info = {}, {}, {}
        for im in range(n_images):
            insts = []
            for k, o in enumerate(objs_here):
                T = np.eye(4)
                T[:3, :3] = random_rotation(rng)
                T[:3, 3] = [xs[k] + rng.uniform(-0.005, 0.005), rng.uniform(-0.02, 0.02), rng.uniform(0.42, 0.5)]
                insts.append(GtPose(o, T))
            objs = [(g.obj_id, g.T_co) for g in insts]
            scene_depth = ren.render_scene(objs, K)
            infs = []
            for g in insts:
                d = ren.render_full(g.obj_id, g.T_co, K)
                n_all = int((d > 0).sum())
                n_vis = int(((d > 0) & (np.abs(d - scene_depth) < 1e-4)).sum())
                infs.append(GtInfo((0, 0, 0, 0), (0, 0, 0, 0), n_all, n_all, n_vis, n_vis / max(1, n_all)))
            write_png(sdir / "depth" / f"{im:06d}.png", depth_to_png(scene_depth, 0.1))
            gt[im], info[im], cams[im] = insts, infs, CameraFrame(K, 0.1)
        write_scene_gt(sdir / "scene_gt.json", gt)
        write_scene_camera(sdir / "scene_camera.json", cams)
        write_scene_gt_info(sdir / "scene_gt_info.json", info)
        targets += targets_from_gt(sid, gt, info, 0.1)
        all_gt[sid] = gt
    write_targets(root / "test_targets_bop19.json", targets)
    ren.close()
    return {"gt": all_gt, "K": K, "infos": infos, "models": models}


def gt_estimates(gt: dict, score: float = 1.0) -> list[Estimate]:
    """Every GT instance as an estimate."""
    return [Estimate(sid, im, g.obj_id, score, g.T_co.copy(), 0.1) for sid, ims in sorted(gt.items())
            for im, insts in sorted(ims.items()) for g in insts]
