"""Scene planning: everything a scene draws from its seed, before anything is rendered.

Each scene gets its own ``SeedSequence(dataset_seed, spawn_key=(scene_id,))`` and independent child streams
for objects, camera, blur, occluders, appearance and measurement noise, so that switching one feature on does
not change what the others draw. The plan holds world-frame poses (metres) at every frame time and, for blurred
frames, at every sub-frame time of the exposure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from poserender.scene import BoxSpec, LightSpec
from synth.config import DatasetConfig

STREAMS = ("objects", "camera", "blur", "occluders", "appearance", "measurement")


def scene_seed(dataset_seed: int, scene_id: int) -> np.random.SeedSequence:
    """The seed of one scene: independent of how many scenes there are and of which worker renders it."""
    return np.random.SeedSequence(dataset_seed, spawn_key=(scene_id,))


def scene_rngs(dataset_seed: int, scene_id: int) -> dict[str, np.random.Generator]:
    children = scene_seed(dataset_seed, scene_id).spawn(len(STREAMS))
    return {name: np.random.default_rng(c) for name, c in zip(STREAMS, children, strict=True)}


@dataclass
class ScenePlan:
    """A scene, fully drawn. Poses are world-frame 4x4 in metres: ``T_wo`` (frames, instances), ``T_wc`` true
    and ``T_wc_measured`` (what a robot or a tracker would read), ``T_wb`` scenery boxes (frames, boxes) with
    ``box_present`` (frames, boxes). ``exposure`` (frames,) is 0 for sharp frames; ``subframes`` maps a blurred
    frame to its sub-frame poses ``(T_wc (S,4,4), T_wo (S,n,4,4), T_wb (S,m,4,4))``."""

    scene_id: int
    obj_ids: list[int]
    timestamps: np.ndarray
    T_wo: np.ndarray
    T_wc: np.ndarray
    T_wc_measured: np.ndarray
    boxes: list[BoxSpec] = field(default_factory=list)
    T_wb: np.ndarray | None = None
    box_present: np.ndarray | None = None
    exposure: np.ndarray | None = None
    subframes: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    lights: list[LightSpec] | None = None
    table_texture: np.ndarray | None = None
    background: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    extra: dict = field(default_factory=dict)


def interpolate_poses(times: np.ndarray, T: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Poses at ``query`` times from samples ``T`` (n, 4, 4) at ``times``: linear in position, slerp in rotation,
    clamped at the ends."""
    query = np.clip(np.asarray(query, float), times[0], times[-1])
    if len(times) == 1:
        return np.repeat(T[:1], len(query), axis=0)
    out = np.repeat(np.eye(4)[None], len(query), axis=0)
    out[:, :3, :3] = Slerp(times, Rotation.from_matrix(T[:, :3, :3]))(query).as_matrix()
    for k in range(3):
        out[:, k, 3] = np.interp(query, times, T[:, k, 3])
    return out


def resolve_object_ids(cfg: DatasetConfig, available: list[int], names: dict[int, str]) -> list[int]:
    """The pool a scene draws from: ``ids`` (``all`` = every model of the models folder) plus user meshes."""
    ids = cfg.scene.objects.ids
    mesh_ids = [m.obj_id for m in cfg.scene.objects.meshes]
    if ids == "all":
        return sorted(set(available) | set(mesh_ids))
    by_name = {n.lower(): i for i, n in names.items()}
    out = []
    for ref in ids:
        if isinstance(ref, int):
            if ref not in available and ref not in mesh_ids:
                raise ValueError(f"scene.objects.ids: object id {ref} is not in the models folder")
            out.append(ref)
        else:
            if ref.lower() not in by_name:
                raise ValueError(f"scene.objects.ids: unknown object name '{ref}' (known: "
                                 f"{', '.join(sorted(names.values()))})")
            out.append(by_name[ref.lower()])
    return out + [i for i in mesh_ids if i not in out]


def read_array_file(path: Path, key: str) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: trajectory file not found")
    if path.suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            if key not in f:
                raise ValueError(f"{path}: no dataset '{key}'")
            return np.asarray(f[key])
    with np.load(path) as data:
        if key not in data:
            raise ValueError(f"{path}: no array '{key}'")
        return np.asarray(data[key])


# --- objects ---------------------------------------------------------------------------------------------------

def _object_poses(cfg: DatasetConfig, models: dict, rng: np.random.Generator, pool: list[int],
                  times: np.ndarray, sub_times: np.ndarray) -> tuple[list[int], np.ndarray, np.ndarray]:
    """(obj_ids, T_wo at frame times (F, n, 4, 4), T_wo at sub-frame times (S_total, n, 4, 4))."""
    oc = cfg.scene.objects
    if oc.motion == "file":
        T = read_array_file(oc.trajectory_file, "T_wo")
        ids = [int(i) for i in read_array_file(oc.trajectory_file, "obj_ids")]
        if T.ndim != 4 or T.shape[1:] != (len(ids), 4, 4) or len(T) < len(times):
            raise ValueError(f"{oc.trajectory_file}: T_wo must be (frames >= {len(times)}, {len(ids)}, 4, 4)")
        T = T[:len(times)].astype(np.float64)
        sub = np.stack([interpolate_poses(times, T[:, i], sub_times) for i in range(len(ids))], axis=1)
        return ids, T, sub
    n = int(rng.integers(oc.count[0], oc.count[1] + 1))
    ids = [int(pool[k]) for k in rng.integers(len(pool), size=n)]
    if oc.motion == "static":
        from poserender.placement import place_on_table

        poses = np.stack(place_on_table([models[i] for i in ids], rng, oc.spacing, oc.gap))
        return (ids, np.broadcast_to(poses[None], (len(times), n, 4, 4)).copy(),
                np.broadcast_to(poses[None], (len(sub_times), n, 4, 4)).copy())
    from synth.motion.object_paths import dmp_object_path

    t0 = min(times[0], sub_times.min(initial=times[0]))
    t1 = max(times[-1], sub_times.max(initial=times[-1]))
    frames, subs = [], []
    for _ in range(n):
        path = dmp_object_path(rng, t1 + 1e-6, oc.workspace, oc.dmp, t_start=t0)
        frames.append(path.at(times)[0])
        subs.append(path.at(sub_times)[0] if len(sub_times) else np.zeros((0, 4, 4)))
    return ids, np.stack(frames, axis=1), np.stack(subs, axis=1)


# --- camera ----------------------------------------------------------------------------------------------------

def _camera_poses(cfg: DatasetConfig, rng: np.random.Generator, rng_meas: np.random.Generator,
                  times: np.ndarray, sub_times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """(T_wc at frames, measured T_wc at frames, T_wc at sub-frame times, extra arrays for the HDF5), from the
    trajectory kind's module (``synth.motion.cameras``)."""
    from synth.motion.cameras import camera_kind

    tc = cfg.scene.camera.trajectory
    m = camera_kind(tc.kind).motion(tc, cfg.scene.fps, times, sub_times, rng, rng_meas)
    T = m.T_wc
    sub = m.sub
    if sub is None:
        sub = interpolate_poses(times, T, sub_times) if len(sub_times) else np.zeros((0, 4, 4))
    measured = m.measured
    if measured is None:
        noise = tc.measured_noise
        if noise.sigma_t > 0 or noise.sigma_r_deg > 0:
            from synth.motion.robot import noisy_pose

            measured = noisy_pose(T, rng_meas, noise.sigma_t, np.radians(noise.sigma_r_deg))
        else:
            measured = T.copy()
    return T, measured, sub, m.extra


# --- blur, occluders, appearance -------------------------------------------------------------------------------

def _blur_schedule(cfg: DatasetConfig, rng: np.random.Generator, times: np.ndarray):
    """(exposure per frame (F,), {frame: sub-frame times (S,)})."""
    bc = cfg.scene.blur
    exposure = np.zeros(len(times))
    subs: dict[int, np.ndarray] = {}
    if bc.fraction <= 0 or bc.exposure_s <= 0:
        return exposure, subs
    n_blur = int(round(bc.fraction * len(times)))
    for k in sorted(rng.choice(len(times), size=n_blur, replace=False).tolist()):
        exposure[k] = bc.exposure_s
        subs[k] = times[k] + bc.exposure_s * ((np.arange(bc.subframes) + 0.5) / bc.subframes - 0.5)
    return exposure, subs


def _occluders(cfg: DatasetConfig, rng: np.random.Generator, times: np.ndarray):
    """(box specs, T_cb or T_wb per box (m, 4, 4), attached-to-camera flag, presence (F, m))."""
    oc = cfg.scene.occluders
    specs, poses, present = [], [], np.zeros((len(times), oc.count), bool)
    duration = times[-1] - times[0] + (times[1] - times[0] if len(times) > 1 else 0.0)
    for j in range(oc.count):
        specs.append(BoxSpec(tuple(oc.half_size), tuple(oc.rgba)))
        T = np.eye(4)
        if oc.frame == "camera":
            shift = rng.uniform(-oc.jitter, oc.jitter, 2) if oc.jitter > 0 else np.zeros(2)
            T[:3, 3] = [oc.offset[0] + shift[0], oc.offset[1] + shift[1], oc.distance]
        else:
            lo, hi = (np.asarray(v, float) for v in cfg.scene.objects.workspace)
            T[:3, 3] = rng.uniform(lo, hi)
            T[:3, :3] = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
        poses.append(T)
        intervals = list(oc.intervals)
        if not intervals:
            length = min(rng.uniform(*oc.duration_s), duration)
            start = times[0] + rng.uniform(0.0, max(duration - length, 0.0))
            intervals = [(start, start + length)]
        for a, b in intervals:
            present[:, j] |= (times >= a) & (times <= b)
    return specs, np.array(poses).reshape(-1, 4, 4), oc.frame == "camera", present


def _appearance(cfg: DatasetConfig, rng: np.random.Generator):
    """(lights or None for the defaults, table texture or None, background gradient or None)."""
    from poserender.scene import random_table_texture

    lc, tc = cfg.scene.lighting, cfg.scene.textures
    lights = None
    if lc.randomize:
        lights = []
        for _ in range(lc.count):
            az, el = rng.uniform(-np.pi, np.pi), rng.uniform(np.radians(35), np.radians(85))
            direction = -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            colour = np.clip(1.0 - rng.uniform(0.0, lc.color_jitter, 3), 0.0, 1.0)
            lights.append(LightSpec(tuple(direction), tuple(rng.uniform(*lc.intensity) * colour)))
    table = random_table_texture(rng) if tc.randomize_table else None
    background = None
    if tc.randomize_background:
        background = (tuple(rng.uniform(0.0, 1.0, 3)), tuple(rng.uniform(0.0, 1.0, 3)))
    return lights, table, background


def plan_scene(cfg: DatasetConfig, scene_id: int, models: dict) -> ScenePlan:
    """Draw a whole scene from its seed (see the module docstring)."""
    rngs = scene_rngs(cfg.seed, scene_id)
    sc = cfg.scene
    times = np.arange(sc.frames) / sc.fps
    pool = resolve_object_ids(cfg, list(models), {i: m.name for i, m in models.items()})
    exposure, sub_times_by_frame = _blur_schedule(cfg, rngs["blur"], times)
    blurred = sorted(sub_times_by_frame)
    sub_times = np.concatenate([sub_times_by_frame[k] for k in blurred]) if blurred else np.zeros(0)
    obj_ids, T_wo, T_wo_sub = _object_poses(cfg, models, rngs["objects"], pool, times, sub_times)
    T_wc, T_wc_meas, T_wc_sub, extra = _camera_poses(cfg, rngs["camera"], rngs["measurement"], times, sub_times)
    specs, T_box, on_camera, present = _occluders(cfg, rngs["occluders"], times)
    m = len(specs)

    def box_poses(T_cam: np.ndarray) -> np.ndarray:
        if on_camera:
            return np.einsum("fij,mjk->fmik", T_cam, T_box) if m else np.zeros((len(T_cam), 0, 4, 4))
        return np.broadcast_to(T_box[None], (len(T_cam), m, 4, 4)).copy()

    T_wb = box_poses(T_wc)
    T_wb_sub = box_poses(T_wc_sub)
    subframes = {}
    offset = 0
    for k in blurred:
        S = len(sub_times_by_frame[k])
        subframes[k] = (T_wc_sub[offset:offset + S], T_wo_sub[offset:offset + S], T_wb_sub[offset:offset + S])
        offset += S
    lights, table, background = _appearance(cfg, rngs["appearance"])
    return ScenePlan(scene_id, obj_ids, times, T_wo, T_wc, T_wc_meas, specs, T_wb, present, exposure, subframes,
                     lights, table, background, extra)

