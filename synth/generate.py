"""Scenes -> files. Plans each scene from its own seed, renders it into a temporary folder and renames it into
place when complete, so an interrupted run leaves no half-written scene under a final name and a rerun
resumes with the scenes that are missing."""

from __future__ import annotations

import copy
import hashlib
import io
import json
import os
import shutil
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import yaml

from posebop.formats.scene_extra import SceneExtra, write_scene_extra
from posebop.images import depth_to_png, encode_png, write_png
from posebop.layout import IMAGE_FOLDERS, MODELS_INFO, DatasetLayout, SceneLayout, scene_dir_name
from posebop.scene import (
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
from posecore import engine as engines
from posecore.errors import ConfigError
from posecore.geometry import invert, pinhole_matrix, so3_log
from synth.config import DatasetConfig, config_from_dict, config_to_dict
from synth.plan import ScenePlan, plan_scene, resolve_object_ids, scene_seed

TMP_PREFIX = ".tmp-"
FINGERPRINT_FILE = "dataset_fingerprint.json"
# Keys that may differ between a run and the run it resumes: scene k depends only on (seed, k), the targets file
# is rebuilt from all scenes at the end of every run, and the GL backend chooses how to render, not what.
RESUME_SAFE_KEYS = ("scenes", "targets_visib_min", "scene.render.backend")
# Keys holding paths: a resumed run compares what the files contain, not where they are.
PATH_KEYS = ("models_dir", "scene.objects.trajectory_file", "scene.camera.trajectory.file")
UINT16_MAX = 65535


def intrinsics_matrix(cfg: DatasetConfig) -> np.ndarray:
    i = cfg.scene.camera.intrinsics
    return pinhole_matrix(i.fx, i.fy, i.cx, i.cy)


def body_twists(T: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame velocities ``[omega; v]`` (n, 6) of a pose sequence (n, 4, 4) by central differences:
    omega in the body frame (rad/s), v the velocity of the frame origin expressed in the body frame (m/s)."""
    n = len(T)
    out = np.zeros((n, 6))
    if n < 2:
        return out
    for k in range(n):
        a, b = max(k - 1, 0), min(k + 1, n - 1)
        span = (b - a) * dt
        R_ab = T[a, :3, :3].T @ T[b, :3, :3]
        out[k, :3] = so3_log(R_ab) / span
        out[k, 3:] = T[k, :3, :3].T @ (T[b, :3, 3] - T[a, :3, 3]) / span
    return out


def _write_h5(path: Path, cfg: DatasetConfig, plan: ScenePlan) -> None:
    dt = 1.0 / cfg.scene.fps
    boxes = {"occluder_T_wb": plan.T_wb, "occluder_present": plan.box_present,
             "occluder_half_size": np.array([b.half_size for b in plan.boxes])} if plan.boxes else {}
    write_scene_extra(path, SceneExtra(
        timestamps=plan.timestamps, obj_ids=np.asarray(plan.obj_ids, dtype=np.int64), T_wc=plan.T_wc,
        T_wc_measured=plan.T_wc_measured, blurred=plan.exposure > 0, exposure_s=plan.exposure, **boxes,
        T_wo=plan.T_wo, camera_twist=body_twists(plan.T_wc, dt),
        object_twist=np.stack([body_twists(plan.T_wo[:, i], dt) for i in range(plan.T_wo.shape[1])], axis=1),
        **{key: np.asarray(value) for key, value in plan.extra.items()},  # robot joints and hand-eye
        seed=int(cfg.seed), scene_id=int(plan.scene_id),
        scene_seed_entropy=str(scene_seed(cfg.seed, plan.scene_id).entropy),
        config_yaml=yaml.safe_dump(config_to_dict(cfg), sort_keys=False)))


def render_scene(cfg: DatasetConfig, plan: ScenePlan, models: dict, scene_dir: Path,
                 progress: engines.Progress = engines.NO_PROGRESS, io_threads: int = 2) -> None:
    """Render every frame of ``plan`` and write the scene's BOP files into ``scene_dir``, telling ``progress``
    of each frame. The calling thread renders; ``io_threads`` pool threads derive each frame's masks and gt_info
    and write its PNGs."""
    from poserender.renderer import OffscreenRenderer
    from poserender.scene import BuiltScene, SceneSpec
    from synth.groundtruth import instance_window, ray_norms

    sc = cfg.scene
    intr = sc.camera.intrinsics
    W, H = intr.width, intr.height
    K = intrinsics_matrix(cfg)
    objs = [models[i] for i in plan.obj_ids]
    appearance = {} if plan.lights is None else {"lights": plan.lights}
    built = BuiltScene(SceneSpec(objects=objs, K=K, width=W, height=H, shadows=sc.render.shadows,
                                 ambient=sc.render.ambient, boxes=plan.boxes, table_texture=plan.table_texture,
                                 background=plan.background, **appearance))
    renderer = OffscreenRenderer(built.model, W, H, shadows=sc.render.shadows)
    rays = ray_norms(K, W, H)
    scale = sc.render.depth_scale
    files = SceneLayout(scene_dir)
    for sub in IMAGE_FOLDERS:
        (scene_dir / sub).mkdir(parents=True, exist_ok=True)
    gt: dict[int, list[GtPose]] = {}
    cams: dict[int, CameraFrame] = {}
    infos: dict[int, list[GtInfo]] = {}
    pending = []  # PNG writes submitted here
    frames: deque = deque()  # (frame, future of its gt_info records), oldest first
    blank = encode_png(np.zeros((H, W), np.uint8), "mask")  # the PNG of every empty mask
    job = partial(_frame_files, cfg=cfg, scene_id=plan.scene_id, files=files, rays=rays, blank=blank,
                  obj_ids=[obj.obj_id for obj in objs])

    def collect(limit: int) -> None:  # frames in order, so infos keeps the frame order and errors come in order
        while len(frames) > limit:
            k_done, fut = frames.popleft()
            infos[k_done] = fut.result()

    try:
        with ThreadPoolExecutor(max_workers=io_threads) as pool:
            for k in range(sc.frames):
                T_wc = plan.T_wc[k]
                boxes = _boxes_at(plan, k)
                built.set_poses(T_wc, list(plan.T_wo[k]), boxes)
                rgb, depth = renderer.render_rgbd(built.data)
                if k in plan.subframes:
                    rgb = _blurred_rgb(built, renderer, plan, k)
                    built.set_poses(T_wc, list(plan.T_wo[k]), boxes)  # ground truth at mid-exposure
                if not sc.sensor.enabled:  # else the frame job writes the recorded (noisy) image
                    pending.append(pool.submit(write_png, files.rgb(k), rgb))
                T_cw = invert(T_wc)
                # this thread only renders; the pool derives the masks and gt_info from the renders (numpy
                # releases the GIL), overlapping the next frame's render
                frame_gt, alone = [], []
                for i, obj in enumerate(objs):
                    T_co = T_cw @ plan.T_wo[k, i]
                    window = instance_window(obj.vertices, T_co, K, W, H)
                    alone.append((window, None if window is None else
                                  renderer.render_alone(built.data, built.object_geoms[i], window)[1]))
                    frame_gt.append(GtPose(obj.obj_id, T_co))
                frames.append((k, pool.submit(job, k, rgb, depth, alone)))
                gt[k] = frame_gt
                cams[k] = CameraFrame(K, scale, T_cw)
                collect(2 * io_threads)  # a few frames in flight: bounded memory, errors surface early
                if len(pending) > 100:
                    for p in pending:
                        p.result()
                    pending.clear()
                progress.add(1)
            collect(0)
            for p in pending:
                p.result()
    finally:
        renderer.close()
    write_scene_gt(files.scene_gt, gt)
    write_scene_camera(files.scene_camera, cams)
    write_scene_gt_info(files.scene_gt_info, infos)
    _write_h5(files.scene_extra, cfg, plan)


def _frame_files(k: int, rgb: np.ndarray, depth: np.ndarray, alone: list, *, cfg: DatasetConfig, scene_id: int,
                 files: SceneLayout, rays: np.ndarray, blank: bytes, obj_ids: list[int]) -> list[GtInfo]:
    """Frame k's depth and mask PNGs (and its RGB when the sensor model records it) written, and its gt_info
    records, from the scene render (``rgb``, ``depth`` in m) and each instance's ``(window, alone depth)``;
    in a pool thread. Raises ConfigError where an object's depth is beyond what uint16 stores."""
    from synth.groundtruth import instance_crops

    H, W = depth.shape
    scale = cfg.scene.render.depth_scale
    # depth that uint16 cannot hold (clipped by depth_to_png): fatal where an object is seen
    saturated = _saturated(depth, 1000.0 / scale)
    depth_png = depth_to_png(depth, scale)
    depth_q = depth_png.astype(np.float64)
    depth_q *= scale / 1000.0
    if cfg.scene.sensor.enabled:  # what the camera records; the ground truth stays the true geometry's
        from synth.camera_noise import recorded_frame

        rgb, depth_png = recorded_frame(cfg, scene_id, k, rgb, depth)
        write_png(files.rgb(k), rgb)
    write_png(files.depth(k), depth_png)
    scene_dist = depth_q * rays
    info = []
    for i, (window, alone_depth) in enumerate(alone):
        g = instance_crops(window, alone_depth, scene_dist, rays)
        if saturated is not None:
            h, w = g.mask.shape
            bad = int(np.count_nonzero(g.mask & saturated[g.v0:g.v0 + h, g.u0:g.u0 + w]))
            if bad:
                raise ConfigError(
                    f"scene {scene_id} frame {k}: {bad} pixels of object {obj_ids[i]} lie beyond the "
                    f"{UINT16_MAX * scale / 1000.0:.3f} m that uint16 depth stores with "
                    f"scene.render.depth_scale {scale}; raise scene.render.depth_scale")
        _write_masks(files.mask(k, i), files.mask_visib(k, i), g, H, W, blank)
        info.append(g.info)
    return info


def _saturated(depth: np.ndarray, per_unit: float) -> np.ndarray | None:
    """Where finite ``depth`` (m) exceeds what uint16 stores at ``per_unit`` PNG units per metre, or None when
    nowhere: the maximum decides that for nearly every frame (rounding keeps ``x * c`` monotonic in x)."""
    top = depth.max(initial=0.0)
    if np.isfinite(top) and not top * per_unit > UINT16_MAX + 0.5:
        return None
    saturated = np.isfinite(depth) & (depth * per_unit > UINT16_MAX + 0.5)
    return saturated if saturated.any() else None


def _write_masks(mask_path: Path, visib_path: Path, g, height: int, width: int, blank: bytes) -> None:
    """An instance's two 0/255 mask PNGs (in an I/O thread) from its crops (``InstanceCrops``). The same pixels
    give the same bytes, so an empty mask is the scene's ``blank`` PNG and an unoccluded instance's masks are
    encoded once."""
    empty = not g.mask.any()
    data = blank if empty else encode_png(g.full(height, width, "mask", np.uint8, 255), "mask")
    if np.array_equal(g.mask, g.mask_visib):
        data_visib = data
    else:
        data_visib = blank if not g.mask_visib.any() else encode_png(
            g.full(height, width, "mask_visib", np.uint8, 255), "mask")
    mask_path.write_bytes(data)
    visib_path.write_bytes(data_visib)


def _boxes_at(plan: ScenePlan, k: int, T_wb: np.ndarray | None = None) -> list[np.ndarray | None]:
    """Scenery box poses of frame k (``T_wb`` overrides the frame's poses, e.g. at a sub-frame); None = absent."""
    if not plan.boxes:
        return []
    poses = plan.T_wb[k] if T_wb is None else T_wb
    return [poses[j] if plan.box_present[k, j] else None for j in range(len(plan.boxes))]


def _blurred_rgb(built, renderer, plan: ScenePlan, k: int) -> np.ndarray:
    """The mean of the sub-frame renders of frame k (object, camera and occluder motion over the exposure)."""
    T_wc_sub, T_wo_sub, T_wb_sub = plan.subframes[k]
    acc = np.zeros((renderer.height, renderer.width, 3))
    for i in range(len(T_wc_sub)):
        built.set_poses(T_wc_sub[i], list(T_wo_sub[i]), _boxes_at(plan, k, T_wb_sub[i]))
        acc += renderer.render_rgb(built.data)
    return np.clip(np.round(acc / len(T_wc_sub)), 0, 255).astype(np.uint8)


# --- dataset level --------------------------------------------------------------------------------------------

# The models of a configuration, loaded once per (worker) process: key -> models (see _scene_models).
_MODELS: dict = {}


def load_scene_models(cfg: DatasetConfig) -> dict:
    """The models folder's models plus the config's user meshes, keyed by obj_id."""
    from poserender.library import load_models
    from synth.objects.user_meshes import load_user_mesh

    models = load_models(cfg.models_dir)
    for mesh_cfg in cfg.scene.objects.meshes:
        if mesh_cfg.obj_id in models:
            raise ValueError(f"scene.objects.meshes: obj_id {mesh_cfg.obj_id} ({mesh_cfg.path}) is already used by "
                             "the models folder")
        models[mesh_cfg.obj_id] = load_user_mesh(mesh_cfg)
    return models


def required_depth_range(cfg: DatasetConfig, models: dict) -> tuple[float, str] | None:
    """(the farthest depth (m) at which the configured camera path can see an object, how it was derived), or
    None when the camera or the objects follow trajectory files (the render-time check, which fails a scene
    whose object depth uint16 clips, covers those). The camera's distance to its centre (hemisphere: the
    radius around ``target``; robot: its nominal position, joint excursions not counted) plus the distance
    from there to the farthest corner of the region the objects occupy (static: the nominal placement square,
    dmp: the workspace with its margin), grown by the largest object's diameter: an upper bound for a
    hemisphere path unless a crowded table grows the square."""
    sc = cfg.scene
    oc, tc = sc.objects, sc.camera.trajectory
    if oc.motion == "file":
        return None
    from synth.motion.cameras import camera_kind

    def region() -> tuple[np.ndarray, str]:
        pool = resolve_object_ids(cfg, list(models), {i: m.name for i, m in models.items()})
        size = max(models[i].diameter for i in pool)
        if oc.motion == "static":
            half = max(oc.count[1] * oc.spacing, 0.05) / 2 + size
            lo, hi = np.array([-half, -half, 0.0]), np.array([half, half, size])
            name = "the placement square"
        else:
            lo = np.asarray(oc.workspace[0], float) - oc.dmp.margin - size
            hi = np.asarray(oc.workspace[1], float) + oc.dmp.margin + size
            name = "the workspace"
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]), name

    return camera_kind(tc.kind).depth_reach(tc, region)


def check_scene_inputs(cfg: DatasetConfig) -> dict:
    """Everything about ``cfg`` that can fail before a file is written: models and user meshes, object ids,
    the symmetry annotation, the depth range of ``render.depth_scale``, trajectory files (scene 0 is planned).
    Returns the models (obj_id -> model); raises ConfigError."""
    from poserender.library import default_models_dir

    try:
        models = load_scene_models(cfg)
        models_src = Path(cfg.models_dir) if cfg.models_dir is not None else default_models_dir()
        if cfg.symmetries == "geometric" and not (models_src / "models_info_geometric.json").is_file():
            raise ConfigError(f"symmetries: geometric needs {models_src / 'models_info_geometric.json'}")
        bound = required_depth_range(cfg, models)
        scale = cfg.scene.render.depth_scale
        if bound is not None and UINT16_MAX * scale / 1000.0 < bound[0]:
            raise ConfigError(f"scene.render.depth_scale: {scale:g} stores depth up to {UINT16_MAX * scale:.1f} mm "
                              f"but objects can be {bound[0]:.2f} m from the camera ({bound[1]}); use at least "
                              f"{np.ceil(bound[0] * 1e6 / UINT16_MAX) / 1e3:g}")
        plan_scene(cfg, 0, models)
    except ConfigError:
        raise
    except ValueError as exc:  # bad models, meshes, object ids or trajectory files
        raise ConfigError(str(exc)) from None
    return models


def check_output_folder(out: Path) -> None:
    """``out`` can be created or is a folder: no part of it is a regular file, and the first existing folder
    on the way is writable."""
    out = Path(out)
    for p in (out, *out.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                raise ConfigError(f"{out}: cannot be a dataset folder: {p} is a file, not a folder")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ConfigError(f"{out}: cannot be a dataset folder: {p} is not writable")
            return


def _content_digest(path: Path) -> str:
    """sha256 of a file, or of a folder's files (names and bytes, in sorted order); 'missing' if absent."""
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        for f in sorted(q for q in path.rglob("*") if q.is_file()):
            h.update(str(f.relative_to(path)).encode() + b"\0")
            h.update(f.read_bytes())
    elif path.is_file():
        h.update(path.read_bytes())
    else:
        return "missing"
    return "sha256:" + h.hexdigest()


def _flatten(data, prefix: str = "") -> dict:
    """``{"a": {"b": 1}, "m": [{"p": 2}]}`` -> ``{"a.b": 1, "m[0].p": 2}``; lists of plain values are leaves."""
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(data, list) and any(isinstance(v, dict) for v in data):
        out = {f"{prefix}.length": len(data)}
        for i, v in enumerate(data):
            out.update(_flatten(v, f"{prefix}[{i}]"))
        return out
    return {prefix: data}


def _is_path_key(key: str) -> bool:
    return key in PATH_KEYS or (key.startswith("scene.objects.meshes[") and key.endswith("].path"))


def _without_safe_keys(nested: dict) -> dict:
    """A copy of a nested config dict without ``RESUME_SAFE_KEYS``."""
    out = copy.deepcopy(nested)
    for key in RESUME_SAFE_KEYS:
        *parents, last = key.split(".")
        node = out
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return out


def config_fingerprint(cfg: DatasetConfig) -> dict:
    """What determines a dataset's scene files: ``config``, the resolved configuration without
    ``RESUME_SAFE_KEYS``, and ``content``, the sha256 of every file it names (path key -> digest; the bundled
    models when ``models_dir`` is null), so that a moved file still matches and an edited one does not."""
    from poserender.library import default_models_dir

    nested = _without_safe_keys(config_to_dict(cfg))
    content = {}
    for key, value in _flatten(nested).items():
        if _is_path_key(key):
            src = value if value is not None else (default_models_dir() if key == "models_dir" else None)
            if src is not None:
                content[key] = _content_digest(Path(src))
    return {"format": 1, "config": nested, "content": content}


def _comparable(nested: dict) -> dict:
    """Flat keys of a stored config, with the defaults of keys it lacks (written by an older version) filled
    in, so that a new key at its default is no difference; as stored when it no longer parses."""
    try:
        nested = config_to_dict(config_from_dict(nested))
    except ConfigError:
        pass
    return {k: v for k, v in _flatten(nested).items() if not any(k == s or k.startswith(s + ".")
                                                                   for s in RESUME_SAFE_KEYS)}


def _stored_fingerprint(out: Path) -> tuple[dict | None, str]:
    """(the fingerprint of the dataset in ``out``, which file gave it); from dataset_config.yaml for a folder
    written before fingerprints existed (no file contents then); (None, '') when there is neither."""
    fp_file, cfg_file = out / FINGERPRINT_FILE, out / "dataset_config.yaml"
    if fp_file.is_file():
        try:
            data = json.loads(fp_file.read_text())
            if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
                raise ValueError("no 'config' mapping")
        except (ValueError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{fp_file}: unreadable ({exc}); use --overwrite to replace the dataset") from None
        return data, str(fp_file)
    if cfg_file.is_file():
        from posecore.config import load_yaml

        try:
            return {"format": 0, "config": load_yaml(cfg_file), "content": {}}, str(cfg_file)
        except ConfigError as exc:
            raise ConfigError(f"{exc}; cannot tell which configuration made {out}: use --overwrite to replace "
                              "it") from None
    return None, ""


def fingerprint_differences(old: dict, new: dict) -> list[str]:
    """``key: old -> new`` for every key whose value (or, for paths, whose file content) differs, in the order
    of the new configuration."""
    a, b = _comparable(old.get("config", {})), _comparable(new.get("config", {}))
    old_content, new_content = old.get("content", {}), new.get("content", {})
    order = {k: i for i, k in enumerate(b)}
    diffs = []
    for key in sorted(set(a) | set(b), key=lambda k: (order.get(k, len(order)), k)):
        va, vb = a.get(key, "(absent)"), b.get(key, "(absent)")
        if _is_path_key(key) and key in old_content and key in new_content:
            if old_content[key] != new_content[key]:
                diffs.append(f"{key}: other file content ({va} -> {vb})")
        elif va != vb:
            diffs.append(f"{key}: {va} -> {vb}")
    return diffs


def check_resume(cfg: DatasetConfig, out: Path, overwrite: bool) -> dict:
    """Refuse to add scenes to a dataset folder made with another configuration (a dataset of mixed seeds or
    image sizes); ``overwrite`` replaces it instead. Returns the fingerprint of ``cfg`` (to store)."""
    out = Path(out)
    new = config_fingerprint(cfg)
    if overwrite or not out.is_dir():
        return new
    old, source = _stored_fingerprint(out)
    if old is None:
        if DatasetLayout(out, cfg.split).scene_ids():
            raise ConfigError(f"{out}: has scenes but no {FINGERPRINT_FILE} or dataset_config.yaml, so which "
                              "configuration made it is unknown; use --overwrite to replace it")
        return new
    diffs = fingerprint_differences(old, new)
    if diffs:
        shown = "; ".join(diffs[:6]) + (f"; and {len(diffs) - 6} more" if len(diffs) > 6 else "")
        raise ConfigError(f"{out}: made with another configuration ({source}): {shown}; use --overwrite to "
                          "replace it or another --out")
    return new


def _models_key(cfg: DatasetConfig) -> str:
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=True)


def _scene_models(cfg: DatasetConfig) -> dict:
    """The models of ``cfg``: loaded on a worker's first scene and kept for its next ones (a cached loader)."""
    key = _models_key(cfg)
    if key not in _MODELS:
        _MODELS.clear()  # one configuration at a time
        _MODELS[key] = load_scene_models(cfg)
    return _MODELS[key]


def _generate_one(scene_id: int, split_dir: Path, cfg: DatasetConfig,
                  progress: engines.Progress = engines.NO_PROGRESS) -> int:
    """Render scene ``scene_id`` into a temporary folder and rename it into place (one engine task). Idempotent:
    a retry after a worker died renders the same bytes again, and finds the scene in place when the dead worker
    had already renamed it."""
    models = _scene_models(cfg)
    final = split_dir / scene_dir_name(scene_id)
    tmp = split_dir / f"{TMP_PREFIX}{scene_dir_name(scene_id)}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        plan = plan_scene(cfg, scene_id, models)
        render_scene(cfg, plan, models, tmp, progress)
        if final.exists():  # an earlier attempt of this task finished it before its worker died
            shutil.rmtree(tmp)
        else:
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


def write_dataset_files(cfg: DatasetConfig, layout: DatasetLayout, models_src: Path, models: dict) -> None:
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
        os.replace(geo, tmp / MODELS_INFO)
    user = [models[m.obj_id] for m in cfg.scene.objects.meshes]
    if user:
        from synth.objects.user_meshes import add_models_to_folder

        add_models_to_folder(tmp, user)
    if dst.exists():
        shutil.rmtree(dst)
    os.replace(tmp, dst)


def write_targets_file(cfg: DatasetConfig, layout: DatasetLayout) -> None:
    targets = []
    for sid in layout.scene_ids():
        gt = read_scene_gt(layout.scene(sid).scene_gt)
        info = read_scene_gt_info(layout.scene(sid).scene_gt_info)
        targets += targets_from_gt(sid, gt, info, cfg.targets_visib_min)
    write_targets(layout.targets_json, targets)


def _differs_from_stored(out: Path, fingerprint: dict) -> bool:
    try:
        old, _ = _stored_fingerprint(out)
    except ConfigError:
        return True
    return old is None or bool(fingerprint_differences(old, fingerprint))


def _write_fingerprint(out: Path, fingerprint: dict) -> None:
    tmp = out / f"{TMP_PREFIX}{FINGERPRINT_FILE}"
    tmp.write_text(json.dumps(fingerprint, indent=1) + "\n")
    os.replace(tmp, out / FINGERPRINT_FILE)


def generate_dataset(cfg: DatasetConfig, out: Path, workers: int = 1, overwrite: bool = False,
                     progress: bool = True, models: dict | None = None,
                     engine: engines.Engine | None = None) -> GenerateReport:
    """Generate (or complete) the dataset ``cfg`` under ``out``; finished scenes are kept unless ``overwrite``.

    Everything that can be refused is checked before a file is written (ConfigError): the inputs
    (:func:`check_scene_inputs`; pass its ``models`` to skip the second load), the output folder, and that a
    folder being resumed was made with the same configuration (:func:`check_resume`; with ``overwrite`` a
    folder made with another one is replaced, its scenes beyond ``cfg.scenes`` removed too).

    ``engine`` runs one task per scene (default: ``workers`` local processes); a Ray engine's workers must see
    ``out`` (checked first: :meth:`posecore.engine.Engine.check_shared`). The bytes do not depend on it."""
    from tqdm import tqdm

    from poserender.library import default_models_dir

    t0 = time.perf_counter()
    out = Path(out)
    check_output_folder(out)
    models = check_scene_inputs(cfg) if models is None else models
    fingerprint = check_resume(cfg, out, overwrite)
    engine = engine if engine is not None else engines.LocalEngine(workers)
    engine.check_shared(next(p for p in (out, *out.absolute().parents) if p.is_dir()))
    layout = DatasetLayout(out, cfg.split)
    models_src = Path(cfg.models_dir) if cfg.models_dir is not None else default_models_dir()
    replaced = overwrite and out.is_dir() and _differs_from_stored(out, fingerprint)
    layout.split_dir.mkdir(parents=True, exist_ok=True)
    for stale in layout.split_dir.glob(f"{TMP_PREFIX}*"):
        shutil.rmtree(stale, ignore_errors=True)  # left by an interrupted run
    if replaced:  # scenes the old configuration made beyond this one's count would make a mixed dataset
        for sid in layout.scene_ids():
            if sid >= cfg.scenes:
                shutil.rmtree(layout.scene_dir(sid))
    _write_fingerprint(out, fingerprint)
    write_dataset_files(cfg, layout, models_src, models)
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
    # the models this process loaded serve the in-process path; pool and Ray workers load their own once
    _MODELS.clear()
    _MODELS[_models_key(cfg)] = models

    def done(_: int, sid: int) -> None:
        generated.append(sid)
        bar_scenes.update(1)

    try:
        engine.map(partial(_generate_one, split_dir=layout.split_dir, cfg=cfg), todo, cpus=1,
                   env={"LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", "1")},
                   label=lambda sid: f"scene {sid}", on_done=done, on_report=bar_frames.update)
    finally:
        bar_frames.close()
        bar_scenes.close()
    for stale in layout.split_dir.glob(f"{TMP_PREFIX}*"):
        shutil.rmtree(stale, ignore_errors=True)  # left by a worker that died (its task was run again)
    write_targets_file(cfg, layout)
    return GenerateReport(out, sorted(generated), skipped, time.perf_counter() - t0, total)


def _tty() -> io.TextIOBase | None:
    import sys

    return sys.stderr
