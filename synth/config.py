"""The scene/dataset configuration schema (YAML), its defaults and its validation.

Every key is documented in ``docs/config.md``; ``synth/configs/`` holds examples (``synth configs``). Loading goes
through :func:`load_config`, which applies ``--set key=value`` overrides and names the file and key of any problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from synth.schema import ConfigError, apply_override, bounded, from_dict, load_yaml, to_dict

ObjectRef = int | str


@dataclass(frozen=True)
class IntrinsicsConfig:
    """Pinhole camera; defaults are the RealSense D415 of HOPE-Video (design.md section 2)."""

    width: int = bounded(640, 16, 4096)
    height: int = bounded(480, 16, 4096)
    fx: float = bounded(614.193, 1.0, 1e5)
    fy: float = bounded(614.193, 1.0, 1e5)
    cx: float = 326.268
    cy: float = 238.851

    def check(self) -> None:
        # a principal point off the image puts every object outside it: a dataset without targets
        for key, value, size in (("cx", self.cx, self.width), ("cy", self.cy, self.height)):
            if not 0 <= value < size:
                raise ConfigError(f"{key}: {value!r} lies outside the image [0, {size})")

    def scaled(self, width: int, height: int) -> IntrinsicsConfig:
        sx, sy = width / self.width, height / self.height
        return IntrinsicsConfig(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                                (self.cy + 0.5) * sy - 0.5)


@dataclass(frozen=True)
class RobotConfig:
    """Eye-in-hand camera on a Franka Panda (see ``synth.motion.robot.RobotCameraConfig``): base pose on the
    table plane, nominal camera view, joint excursion, and measurement noise of the recorded camera pose."""

    base_xyz: tuple[float, float, float] = (-0.6, 0.0, 0.0)
    base_yaw_deg: float = 0.0
    camera_position: tuple[float, float, float] = (-0.3, 0.0, 0.85)
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.4)
    hand_eye_xyz: tuple[float, float, float] = (0.05, 0.0, 0.04)
    amplitude: float = bounded(0.12, 0.0, 1.0, "rad, per-joint excursion")
    n_sines: int = bounded(3, 1, 10)
    min_frequency_hz: float = bounded(0.03, 0.0, 10.0)
    max_frequency_hz: float = bounded(0.2, 0.0, 10.0)
    joint_noise: float = bounded(1e-3, 0.0, 0.1, "rad, std of each joint reading")
    hand_eye_sigma_t: float = bounded(0.002, 0.0, 0.1, "m, std of the hand-eye calibration error")
    hand_eye_sigma_r_deg: float = bounded(0.2, 0.0, 10.0)

    def check(self) -> None:
        if self.min_frequency_hz > self.max_frequency_hz:
            raise ConfigError("min_frequency_hz exceeds max_frequency_hz")
        if self.camera_position == self.look_at:
            raise ConfigError("look_at: equals camera_position (no viewing direction)")


@dataclass(frozen=True)
class PoseNoiseConfig:
    """Noise of the recorded (measured) camera pose of a free camera: a right perturbation by a Gaussian twist."""

    sigma_t: float = bounded(0.0, 0.0, 1.0, "m")
    sigma_r_deg: float = bounded(0.0, 0.0, 90.0, "deg")


@dataclass(frozen=True)
class CameraPathConfig:
    """``hemisphere``: a random walk on a sphere around ``target`` (metres, world frame; the table top is
    z = 0), looking at it: continuous (``angular_speed_deg``, ``smoothness_s``) or, with ``key_interval_s > 0``,
    through random keys every ``key_interval_s`` s (the authors' Blender camera: a key every 10 frames), each a step
    of exponentially distributed angle (mean ``key_step_deg``) in a uniformly random direction, joined by a C2
    cubic spline. ``robot``: a camera on a Panda's flange (``robot``). ``file``: poses ``T_wc``
    (frames, 4, 4) from an .npz/.h5 file (key ``T_wc``)."""

    kind: Literal["hemisphere", "robot", "file"] = "hemisphere"
    radius: float = bounded(0.5, 0.05, 10.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    elevation_deg: tuple[float, float] = bounded((25.0, 75.0), 5.0, 85.0)
    angular_speed_deg: float = bounded(12.0, 0.0, 180.0, "typical speed along the sphere, deg/s")
    smoothness_s: float = bounded(0.6, 0.05, 10.0, "time scale of speed changes, s")
    key_interval_s: float = bounded(0.0, 0.0, 100.0, "s between random keys; 0 = the continuous smooth walk")
    key_step_deg: float = bounded(32.0, 0.0, 90.0, "mean angle between consecutive keys, deg")
    robot: RobotConfig = field(default_factory=RobotConfig)
    file: Path | None = None
    measured_noise: PoseNoiseConfig = field(default_factory=PoseNoiseConfig)

    def check(self) -> None:
        lo, hi = self.elevation_deg
        if lo > hi:
            raise ConfigError(f"elevation_deg: lower bound {lo} exceeds upper bound {hi}")
        if self.kind == "file" and self.file is None:
            raise ConfigError("kind: file needs 'file'")


@dataclass(frozen=True)
class CameraConfig:
    intrinsics: IntrinsicsConfig = field(default_factory=IntrinsicsConfig)
    trajectory: CameraPathConfig = field(default_factory=CameraPathConfig)


@dataclass(frozen=True)
class UserMeshConfig:
    """A user's own mesh (OBJ, PLY, STL, ... as trimesh reads it) added to the object pool. ``scale`` converts
    file units to metres (0.001 for millimetres). The mesh is re-centred on its bounding-box centre and written
    into the dataset's ``models/`` as ``obj_{obj_id:06d}.ply`` (mm), like any BOP model."""

    path: Path
    obj_id: int = bounded(100, 1, 999999)
    name: str = ""
    scale: float = bounded(1.0, 1e-6, 1e3)
    rgba: tuple[float, float, float, float] = bounded((0.7, 0.7, 0.7, 1.0), 0.0, 1.0)


@dataclass(frozen=True)
class DmpConfig:
    """Object motion on Cartesian DMPs between random SE(3) waypoints (``synth.motion.object_paths``)."""

    n_basis: int = bounded(10, 1, 100)
    alpha: float = bounded(25.0, 0.1, 1000.0)
    beta: float = bounded(6.25, 0.01, 1000.0)
    segment_s: float = bounded(20.0 / 3.0, 0.05, 100.0, "s per waypoint-to-waypoint segment (authors: 200 frames)")
    weight_scale: float = bounded(500.0, 0.0, 1e5)
    position_scale: float = bounded(0.25, 0.0, 10.0, "m per DMP weight unit / weight_scale (authors: 0.25)")
    rotation_scale: float = bounded(1.0, 0.0, 10.0, "rad per DMP weight unit / weight_scale (authors: 1, unscaled)")
    max_speed: float = bounded(0.05, 0.0, 10.0, "m/s, waypoint velocities")
    max_angular_speed: float = bounded(0.2, 0.0, 50.0, "rad/s")
    margin: float = bounded(0.15, 0.0, 1.0, "m a segment may leave the workspace before it is redrawn")
    max_waypoint_rotation_deg: float = bounded(180.0, 0.0, 180.0, "orientation change between waypoints; "
                                               "180 = independent uniformly random orientations")
    blend: float = bounded(0.2, 0.0, 1.0, "fraction of a segment over which its start acceleration is blended "
                           "from the previous segment's end (C2 waypoints); 0 = plain DMP segments (C1)")


@dataclass(frozen=True)
class ObjectsConfig:
    """Which objects a scene has and how they move.

    ``ids`` are HOPE ids or names (or ``all``), plus the ids of ``meshes``; ``count`` is drawn uniformly in
    ``[min, max]`` from them with replacement. ``motion: static``: objects rest on the table in a square of side
    ``count x spacing`` (grown when they do not fit), on natural faces, with random yaw. ``motion: dmp``: each
    object follows its own DMP path inside ``workspace`` (world box, m); collisions between moving objects are
    ignored, as in the paper. ``motion: file``: ``trajectory_file`` (.npz/.h5) gives ``T_wo`` (frames, n, 4, 4)
    and ``obj_ids`` (n,)."""

    ids: Literal["all"] | tuple[ObjectRef, ...] = "all"
    count: tuple[int, int] = bounded((5, 10), 1, 50)
    spacing: float = bounded(0.04, 0.005, 1.0)
    gap: float = bounded(0.005, 0.0, 0.5, "minimum gap between footprints, m")
    meshes: tuple[UserMeshConfig, ...] = ()
    motion: Literal["static", "dmp", "file"] = "static"
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = ((-0.25, -0.25, 0.3), (0.25, 0.25, 0.8))
    dmp: DmpConfig = field(default_factory=DmpConfig)
    trajectory_file: Path | None = None

    def check(self) -> None:
        if self.count[0] > self.count[1]:
            raise ConfigError(f"count: min {self.count[0]} exceeds max {self.count[1]}")
        if isinstance(self.ids, tuple) and not self.ids and not self.meshes:
            raise ConfigError("ids: empty list")
        if any(lo >= hi for lo, hi in zip(*self.workspace, strict=True)):
            raise ConfigError("workspace: each min must be below its max")
        if self.motion == "file" and self.trajectory_file is None:
            raise ConfigError("motion: file needs 'trajectory_file'")


@dataclass(frozen=True)
class BlurConfig:
    """Motion blur on a random ``fraction`` of frames: the mean of ``subframes`` renders spread over
    ``exposure_s`` centred on the frame time (ground truth is at mid-exposure, the frame time)."""

    fraction: float = bounded(0.0, 0.0, 1.0)
    exposure_s: float = bounded(0.02, 0.0, 1.0)
    subframes: int = bounded(8, 2, 64)


@dataclass(frozen=True)
class OccluderConfig:
    """Uniform-colour boxes (scenery, not GT targets). ``frame: camera``: held ``distance`` m in front of the
    camera, centred at ``offset`` (m, camera x/y) plus a random shift up to ``jitter`` m, so that they cover the
    same part of the image (the paper's black rectangle over the frame centre). ``frame: world``: at a random
    point of ``scene.objects.workspace``. Each occluder is present over one interval per entry of ``intervals``
    (s), or, when that is empty, over one random interval of ``duration_s``."""

    count: int = bounded(0, 0, 20)
    frame: Literal["camera", "world"] = "camera"
    half_size: tuple[float, float, float] = bounded((0.04, 0.03, 0.005), 0.001, 5.0)
    distance: float = bounded(0.3, 0.02, 10.0)
    offset: tuple[float, float] = (0.0, 0.0)
    jitter: float = bounded(0.03, 0.0, 1.0)
    rgba: tuple[float, float, float, float] = bounded((0.05, 0.05, 0.05, 1.0), 0.0, 1.0)
    intervals: tuple[tuple[float, float], ...] = ()
    duration_s: tuple[float, float] = bounded((1.0, 3.0), 0.0, 1e5)

    def check(self) -> None:
        for i, (start, end) in enumerate(self.intervals):
            if end < start:
                raise ConfigError(f"intervals[{i}]: ends ({end}) before it starts ({start})")
        if self.duration_s[0] > self.duration_s[1]:
            raise ConfigError(f"duration_s: min {self.duration_s[0]} exceeds max {self.duration_s[1]}")


@dataclass(frozen=True)
class LightingConfig:
    """Off by default (the paper's fixed lights); ``randomize`` draws, per scene, ``count`` directional lights
    with random directions from above, intensities in ``intensity`` and colours ``color_jitter`` away from white."""

    randomize: bool = False
    count: int = bounded(2, 1, 8)
    intensity: tuple[float, float] = bounded((0.3, 0.8), 0.0, 2.0)
    color_jitter: float = bounded(0.2, 0.0, 1.0)

    def check(self) -> None:
        if self.intensity[0] > self.intensity[1]:
            raise ConfigError(f"intensity: min {self.intensity[0]} exceeds max {self.intensity[1]}")


@dataclass(frozen=True)
class TexturesConfig:
    """Off by default; ``randomize_table`` draws a table colour and pattern per scene, ``randomize_background``
    a background colour gradient (otherwise black)."""

    randomize_table: bool = False
    randomize_background: bool = False


@dataclass(frozen=True)
class RenderConfig:
    backend: Literal["auto", "egl", "osmesa"] = "auto"
    shadows: bool = False
    depth_scale: float = bounded(0.1, 1e-3, 10.0, "depth_mm = png value x depth_scale")
    ambient: float = bounded(0.35, 0.0, 1.0)


@dataclass(frozen=True)
class SceneConfig:
    frames: int = bounded(351, 1, 100000)
    fps: float = bounded(30.0, 0.1, 1000.0)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    blur: BlurConfig = field(default_factory=BlurConfig)
    occluders: OccluderConfig = field(default_factory=OccluderConfig)
    lighting: LightingConfig = field(default_factory=LightingConfig)
    textures: TexturesConfig = field(default_factory=TexturesConfig)

    def check(self) -> None:
        times = np.arange(self.frames) / self.fps  # the frame times of synth.plan
        for i, (start, end) in enumerate(self.occluders.intervals):
            if not np.any((times >= start) & (times <= end)):  # the occluder would never appear
                raise ConfigError(f"occluders.intervals[{i}]: [{start}, {end}] s holds no frame time (frames at "
                                  f"0 to {times[-1]:.4g} s)")


@dataclass(frozen=True)
class DatasetConfig:
    """A whole dataset: ``scenes`` scenes, all drawn from ``seed``."""

    name: str = "SynthHOPE"
    split: str = "test"
    scenes: int = bounded(10, 1, 100000)
    seed: int = bounded(0, 0, 2**63 - 1)
    models_dir: Path | None = None
    symmetries: Literal["none", "geometric"] = "none"
    targets_visib_min: float = bounded(0.1, 0.0, 1.0, "visib_fract threshold of test_targets_bop19.json")
    scene: SceneConfig = field(default_factory=SceneConfig)

    def check(self) -> None:
        if "_" in self.name or not self.name:
            raise ConfigError(f"name: '{self.name}' must be non-empty without '_' (BOP results file names)")
        if not self.split or self.split in (".", "..") or any(c in self.split for c in "/\\"):
            raise ConfigError(f"split: '{self.split}' must be a folder name (test, val, ...)")


def config_from_dict(data: dict, source: str = "<config>") -> DatasetConfig:
    """Validate a plain dict; errors read ``SOURCE: key.path: problem``."""
    try:
        return from_dict(DatasetConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path: Path | None, overrides: list[str] | tuple[str, ...] = ()) -> DatasetConfig:
    """Load a YAML config (``None`` = all defaults) with ``key=value`` overrides applied on top."""
    data = load_yaml(path) if path is not None else {}
    source = str(path) if path is not None else "<defaults>"
    for assignment in overrides:
        try:
            apply_override(data, assignment)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    cfg = config_from_dict(data, source)
    if path is not None:
        cfg = resolve_paths(cfg, Path(path).parent)
    return cfg


def resolve_paths(cfg: DatasetConfig, base: Path) -> DatasetConfig:
    """Make the config's relative paths (models_dir, meshes, trajectory files) relative to ``base``."""

    def fix(p: Path | None) -> Path | None:
        return p if p is None or p.is_absolute() else (base / p).resolve()

    sc = cfg.scene
    objects = replace(sc.objects, meshes=tuple(replace(m, path=fix(m.path)) for m in sc.objects.meshes),
                      trajectory_file=fix(sc.objects.trajectory_file))
    traj = replace(sc.camera.trajectory, file=fix(sc.camera.trajectory.file))
    scene = replace(sc, objects=objects, camera=replace(sc.camera, trajectory=traj))
    return replace(cfg, models_dir=fix(cfg.models_dir), scene=scene)


def config_to_dict(cfg: DatasetConfig) -> dict:
    return to_dict(cfg)
