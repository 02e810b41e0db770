"""Scenes -> files. Plans each scene from its own seed, renders it into a temporary folder and renames it into
place when complete, so an interrupted run leaves no half-written scene under a final name and a rerun
resumes with the scenes that are missing."""

from __future__ import annotations

import io
import multiprocessing as mp
import os
import shutil
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from bop.images import depth_to_png, write_png
from bop.layout import DatasetLayout
from bop.poses import invert
from bop.scene import (
    CameraFrame,
    CameraIntrinsics,
    GtInfo,
    GtPose,
    read_scene_gt,
    read_scene_gt_info,
    targets_from_gt,
    write_camera_json,
    write_scene_camera,
    write_scene_gt,
    write_scene_gt_info,
    write_targets,
)
from synth.config import DatasetConfig, config_to_dict

TMP_PREFIX = ".tmp-"


def scene_seed(dataset_seed: int, scene_id: int) -> np.random.SeedSequence:
    """The seed of one scene: independent of how many scenes there are and of which worker renders it."""
    return np.random.SeedSequence(dataset_seed, spawn_key=(scene_id,))


def intrinsics_matrix(cfg: DatasetConfig) -> np.ndarray:
    i = cfg.scene.camera.intrinsics
    return np.array([[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]])


@dataclass
class ScenePlan:
    """Everything drawn from a scene's seed: which objects, where, and the camera path (world frame, m)."""

    scene_id: int
    obj_ids: list[int]
    T_wo: np.ndarray  # (frames, instances, 4, 4)
    T_wc: np.ndarray  # (frames, 4, 4)
    timestamps: np.ndarray  # (frames,) s
    seed_entropy: int
    extra: dict = field(default_factory=dict)


def resolve_object_ids(cfg: DatasetConfig, available: Sequence[int], names: dict[int, str]) -> list[int]:
    """The pool of ids a scene draws from (``all`` = every model in the models folder)."""
    ids = cfg.scene.objects.ids
    if ids == "all":
        return sorted(available)
    by_name = {n.lower(): i for i, n in names.items()}
    out = []
    for ref in ids:
        if isinstance(ref, int):
            if ref not in available:
                raise ValueError(f"scene.objects.ids: object id {ref} is not in the models folder")
            out.append(ref)
        else:
            if ref.lower() not in by_name:
                raise ValueError(f"scene.objects.ids: unknown object name '{ref}' (known: "
                                 f"{', '.join(sorted(names.values()))})")
            out.append(by_name[ref.lower()])
    return out


def plan_static_scene(cfg: DatasetConfig, scene_id: int, models: dict) -> ScenePlan:
    """Static scene: objects drawn with replacement, resting on the table; camera on a hemisphere walk."""
    from synth.motion.camera_paths import hemisphere_walk
    from synth.placement import place_on_table

    ss = scene_seed(cfg.seed, scene_id)
    rng = np.random.default_rng(ss)
    sc = cfg.scene
    pool = resolve_object_ids(cfg, list(models), {i: m.name for i, m in models.items()})
    n = int(rng.integers(sc.objects.count[0], sc.objects.count[1] + 1))
    obj_ids = [int(pool[k]) for k in rng.integers(len(pool), size=n)]
    poses = place_on_table([models[i] for i in obj_ids], rng, sc.objects.spacing, sc.objects.gap)
    T_wc = hemisphere_walk(sc.camera.trajectory, sc.frames, sc.fps, rng)
    T_wo = np.broadcast_to(np.stack(poses)[None], (sc.frames, n, 4, 4)).copy()
    return ScenePlan(scene_id, obj_ids, T_wo, T_wc, np.arange(sc.frames) / sc.fps, int(ss.entropy))


def body_twists(T: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame velocities ``[omega; v]`` (n, 6) of a pose sequence (n, 4, 4) by central differences:
    omega in the body frame (rad/s), v the velocity of the frame origin expressed in the body frame (m/s)."""
    from scipy.spatial.transform import Rotation

    n = len(T)
    out = np.zeros((n, 6))
    if n < 2:
        return out
    for k in range(n):
        a, b = max(k - 1, 0), min(k + 1, n - 1)
        span = (b - a) * dt
        R_ab = T[a, :3, :3].T @ T[b, :3, :3]
        out[k, :3] = Rotation.from_matrix(R_ab).as_rotvec() / span
        out[k, 3:] = T[k, :3, :3].T @ (T[b, :3, 3] - T[a, :3, 3]) / span
    return out


def _write_h5(path: Path, cfg: DatasetConfig, plan: ScenePlan) -> None:
    import h5py

    dt = 1.0 / cfg.scene.fps
    with h5py.File(path, "w", track_order=True) as f:
        kw = dict(track_times=False)
        f.attrs["seed"] = int(cfg.seed)
        f.attrs["scene_id"] = int(plan.scene_id)
        f.attrs["scene_seed_entropy"] = str(plan.seed_entropy)
        f.attrs["config_yaml"] = yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
        f.attrs["conventions"] = ("T_ab maps frame b to frame a, metres; OpenCV camera; twists [omega; v] in the "
                                  "body frame, v = origin velocity in body axes")
        f.create_dataset("timestamps", data=plan.timestamps, **kw)
        f.create_dataset("obj_ids", data=np.asarray(plan.obj_ids, dtype=np.int64), **kw)
        f.create_dataset("T_wc", data=plan.T_wc, **kw)
        f.create_dataset("T_wo", data=plan.T_wo, **kw)
        f.create_dataset("camera_twist", data=body_twists(plan.T_wc, dt), **kw)
        f.create_dataset("object_twist", data=np.stack([body_twists(plan.T_wo[:, i], dt)
                                                        for i in range(plan.T_wo.shape[1])], axis=1), **kw)
        for key, value in plan.extra.items():
            f.create_dataset(key, data=value, **kw)


def render_scene(cfg: DatasetConfig, plan: ScenePlan, models: dict, scene_dir: Path,
                 on_frame: Callable[[int], None] | None = None, io_threads: int = 2) -> None:
    """Render every frame of ``plan`` and write the scene's BOP files into ``scene_dir``."""
    from render.renderer import OffscreenRenderer
    from synth.groundtruth import instance_ground_truth, ray_norms
    from synth.scene import BuiltScene, SceneSpec

    sc = cfg.scene
    intr = sc.camera.intrinsics
    W, H = intr.width, intr.height
    K = intrinsics_matrix(cfg)
    objs = [models[i] for i in plan.obj_ids]
    built = BuiltScene(SceneSpec(objects=objs, K=K, width=W, height=H, shadows=sc.render.shadows,
                                 ambient=sc.render.ambient))
    renderer = OffscreenRenderer(built.model, W, H, shadows=sc.render.shadows)
    rays = ray_norms(K, W, H)
    scale = sc.render.depth_scale
    for sub in ("rgb", "depth", "mask", "mask_visib"):
        (scene_dir / sub).mkdir(parents=True, exist_ok=True)
    gt: dict[int, list[GtPose]] = {}
    cams: dict[int, CameraFrame] = {}
    infos: dict[int, list[GtInfo]] = {}
    pending = []
    try:
        with ThreadPoolExecutor(max_workers=io_threads) as pool:
            for k in range(sc.frames):
                T_wc = plan.T_wc[k]
                built.set_poses(T_wc, list(plan.T_wo[k]))
                rgb, depth = renderer.render_rgbd(built.data)
                depth_png = depth_to_png(depth, scale)
                depth_q = depth_png.astype(np.float64) * (scale / 1000.0)
                scene_dist = depth_q * rays
                T_cw = invert(T_wc)
                frame_gt, frame_info = [], []
                pending.append(pool.submit(write_png, scene_dir / "rgb" / f"{k:06d}.png", rgb))
                pending.append(pool.submit(write_png, scene_dir / "depth" / f"{k:06d}.png", depth_png))
                for i, obj in enumerate(objs):
                    T_co = T_cw @ plan.T_wo[k, i]
                    g = instance_ground_truth(renderer, built.data, built.object_geoms[i], obj.vertices, T_co,
                                              depth_q, K, scene_dist)
                    frame_gt.append(GtPose(obj.obj_id, T_co))
                    frame_info.append(g.info)
                    pending.append(pool.submit(write_png, scene_dir / "mask" / f"{k:06d}_{i:06d}.png",
                                               g.mask.astype(np.uint8) * 255, "mask"))
                    pending.append(pool.submit(write_png, scene_dir / "mask_visib" / f"{k:06d}_{i:06d}.png",
                                               g.mask_visib.astype(np.uint8) * 255, "mask"))
                gt[k], infos[k] = frame_gt, frame_info
                cams[k] = CameraFrame(K, scale, T_cw)
                if len(pending) > 400:  # keep memory bounded and surface write errors early
                    for p in pending:
                        p.result()
                    pending.clear()
                if on_frame is not None:
                    on_frame(1)
            for p in pending:
                p.result()
    finally:
        renderer.close()
    write_scene_gt(scene_dir / "scene_gt.json", gt)
    write_scene_camera(scene_dir / "scene_camera.json", cams)
    write_scene_gt_info(scene_dir / "scene_gt_info.json", infos)
    _write_h5(scene_dir / "scene_extra.h5", cfg, plan)


def plan_scene(cfg: DatasetConfig, scene_id: int, models: dict) -> ScenePlan:
    return plan_static_scene(cfg, scene_id, models)


# --- dataset level --------------------------------------------------------------------------------------------

_WORKER: dict = {}


def _load_models(cfg: DatasetConfig) -> dict:
    from synth.objects.library import load_models

    return load_models(cfg.models_dir)


def _worker_init(cfg: DatasetConfig, queue) -> None:
    os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER["cfg"] = cfg
    _WORKER["models"] = _load_models(cfg)
    _WORKER["queue"] = queue


def _generate_one(scene_id: int, split_dir: Path, cfg: DatasetConfig | None = None, models: dict | None = None,
                  on_frame: Callable[[int], None] | None = None) -> int:
    cfg = cfg or _WORKER["cfg"]
    models = models if models is not None else _WORKER["models"]
    if on_frame is None and "queue" in _WORKER:
        queue = _WORKER["queue"]

        def on_frame(n: int) -> None:
            queue.put(n)

    final = split_dir / f"{scene_id:06d}"
    tmp = split_dir / f"{TMP_PREFIX}{scene_id:06d}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        plan = plan_scene(cfg, scene_id, models)
        render_scene(cfg, plan, models, tmp, on_frame)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return scene_id


@dataclass
class GenerateReport:
    out: Path
    generated: list[int]
    skipped: list[int]
    seconds: float
    frames: int

    def __str__(self) -> str:
        fps = self.frames / self.seconds if self.seconds > 0 else float("nan")
        return (f"{self.out}: generated {len(self.generated)} scene(s), skipped {len(self.skipped)} finished "
                f"one(s); {self.frames} frames in {self.seconds:.1f} s ({fps:.1f} frames/s)")


def write_dataset_files(cfg: DatasetConfig, layout: DatasetLayout, models_src: Path) -> None:
    """camera.json and models/ (with the chosen symmetry annotation as models_info.json)."""
    intr = cfg.scene.camera.intrinsics
    layout.root.mkdir(parents=True, exist_ok=True)
    write_camera_json(layout.camera_json, CameraIntrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.cx,
                                                           intr.cy, cfg.scene.render.depth_scale))
    dst = layout.models_dir
    tmp = layout.root / f"{TMP_PREFIX}models"
    if tmp.exists():
        shutil.rmtree(tmp)
    shutil.copytree(models_src, tmp)
    if cfg.symmetries == "geometric":
        geo = tmp / "models_info_geometric.json"
        if not geo.is_file():
            raise FileNotFoundError(f"{models_src}: symmetries=geometric needs models_info_geometric.json")
        os.replace(geo, tmp / "models_info.json")
    if dst.exists():
        shutil.rmtree(dst)
    os.replace(tmp, dst)


def write_targets_file(cfg: DatasetConfig, layout: DatasetLayout) -> None:
    targets = []
    for sid in layout.scene_ids():
        gt = read_scene_gt(layout.scene_file(sid, "scene_gt.json"))
        info = read_scene_gt_info(layout.scene_file(sid, "scene_gt_info.json"))
        targets += targets_from_gt(sid, gt, info, cfg.targets_visib_min)
    write_targets(layout.targets_json, targets)


def generate_dataset(cfg: DatasetConfig, out: Path, workers: int = 1, overwrite: bool = False,
                     progress: bool = True) -> GenerateReport:
    """Generate (or complete) the dataset ``cfg`` under ``out``; finished scenes are kept unless ``overwrite``."""
    from tqdm import tqdm

    from synth.objects.library import default_models_dir

    t0 = time.perf_counter()
    out = Path(out)
    layout = DatasetLayout(out, cfg.split)
    models_src = Path(cfg.models_dir) if cfg.models_dir is not None else default_models_dir()
    models = _load_models(cfg)
    layout.split_dir.mkdir(parents=True, exist_ok=True)
    for stale in layout.split_dir.glob(f"{TMP_PREFIX}*"):
        shutil.rmtree(stale, ignore_errors=True)  # left by an interrupted run
    write_dataset_files(cfg, layout, models_src)
    todo, skipped = [], []
    for sid in range(cfg.scenes):
        final = layout.scene_dir(sid)
        if final.exists() and not overwrite:
            skipped.append(sid)
            continue
        if final.exists():
            shutil.rmtree(final)
        todo.append(sid)
    (out / "dataset_config.yaml").write_text(yaml.safe_dump(config_to_dict(cfg), sort_keys=False))
    total = len(todo) * cfg.scene.frames
    bar_frames = tqdm(total=total, desc="frames", unit="fr", disable=not progress, position=1, leave=False,
                      file=_tty())
    bar_scenes = tqdm(total=len(todo), desc="scenes", unit="sc", disable=not progress, position=0, file=_tty())
    generated = []
    try:
        if workers <= 1 or len(todo) <= 1:
            for sid in todo:
                generated.append(_generate_one(sid, layout.split_dir, cfg, models, bar_frames.update))
                bar_scenes.update(1)
        else:
            ctx = mp.get_context("spawn")
            queue = ctx.Queue()
            with ctx.Pool(min(workers, len(todo)), initializer=_worker_init, initargs=(cfg, queue)) as pool:
                results = [pool.apply_async(_generate_one, (sid, layout.split_dir)) for sid in todo]
                while results:
                    while not queue.empty():
                        bar_frames.update(queue.get())
                    for r in [r for r in results if r.ready()]:
                        generated.append(r.get())  # re-raises a worker's exception
                        bar_scenes.update(1)
                        results.remove(r)
                    time.sleep(0.05)
                while not queue.empty():
                    bar_frames.update(queue.get())
    finally:
        bar_frames.close()
        bar_scenes.close()
    write_targets_file(cfg, layout)
    return GenerateReport(out, sorted(generated), skipped, time.perf_counter() - t0, total)


def _tty() -> io.TextIOBase | None:
    import sys

    return sys.stderr
