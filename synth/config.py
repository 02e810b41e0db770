"""The scene/dataset configuration (YAML): its models, defaults, bounds and cross-field checks.

Every key is documented in ``docs/config.md`` (generated from these models: ``python scripts/config_docs.py``);
``synth/configs/`` holds examples (``synth configs`` lists them). Loading goes through :func:`load_config`, which
applies ``--set key=value`` overrides and names the file and key of any problem. Units: metres, seconds, degrees
where a key ends in ``_deg``; world frame with the table top at z = 0.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from posebop.layout import DEFAULT_FPS
from posecore.config import Bool, Float, FloatIn, Int, IntIn, Str, config_model, load_model, to_dict, validate
from synth.motion.cameras import KINDS as CAMERA_KINDS

ObjectRef = Int | Str
Vec3 = tuple[Float, Float, Float]
Unit = FloatIn(0.0, 1.0)
RGBA = tuple[Unit, Unit, Unit, Unit]


@config_model
class IntrinsicsConfig:
    """Pinhole camera (pixels); defaults are the RealSense D415 of HOPE-Video. The principal point must lie
    inside the image."""

    width: Int = Field(640, ge=16, le=4096)
    height: Int = Field(480, ge=16, le=4096)
    fx: Float = Field(614.193, ge=1.0, le=1e5)
    fy: Float = Field(614.193, ge=1.0, le=1e5)
    cx: Float = 326.268
    cy: Float = 238.851

    @model_validator(mode="after")
    def _principal_point_in_image(self) -> IntrinsicsConfig:
        # a principal point off the image puts every object outside it: a dataset without targets
        for key, value, size in (("cx", self.cx, self.width), ("cy", self.cy, self.height)):
            if not 0 <= value < size:
                raise ValueError(f"{key}: {value!r} lies outside the image [0, {size})")
        return self

    def scaled(self, width: int, height: int) -> IntrinsicsConfig:
        sx, sy = width / self.width, height / self.height
        return IntrinsicsConfig(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                                (self.cy + 0.5) * sy - 0.5)


@config_model
class RobotConfig:
    """Eye-in-hand camera on a Franka Panda (``kind: robot``; ``synth.motion.robot``): smooth joint-space motion
    around a nominal configuration solved by IK, forward kinematics with pinocchio; the measured pose is FK of
    noisy joint readings with a slightly wrong hand-eye calibration. Positions in metres (world frame)."""

    base_xyz: Vec3 = Field((-0.6, 0.0, 0.0), description="robot base (panda_link0) on the table plane")
    base_yaw_deg: Float = Field(0.0, description="base yaw; 0: its x axis points at the table centre")
    camera_position: Vec3 = Field((-0.3, 0.0, 0.85), description="nominal camera position")
    look_at: Vec3 = Field((0.0, 0.0, 0.4), description="point the nominal camera looks at")
    hand_eye_xyz: Vec3 = Field((0.05, 0.0, 0.04), description="camera offset in the flange frame")
    amplitude: Float = Field(0.12, ge=0.0, le=1.0, description="per-joint excursion, rad")
    n_sines: Int = Field(3, ge=1, le=10, description="sinusoids summed per joint")
    min_frequency_hz: Float = Field(0.03, ge=0.0, le=10.0)
    max_frequency_hz: Float = Field(0.2, ge=0.0, le=10.0)
    joint_noise: Float = Field(1e-3, ge=0.0, le=0.1, description="std of each joint reading, rad")
    hand_eye_sigma_t: Float = Field(0.002, ge=0.0, le=0.1, description="std of the hand-eye error per axis, m")
    hand_eye_sigma_r_deg: Float = Field(0.2, ge=0.0, le=10.0, description="std of the hand-eye error per axis")

    @model_validator(mode="after")
    def _consistent(self) -> RobotConfig:
        if self.min_frequency_hz > self.max_frequency_hz:
            raise ValueError("min_frequency_hz: exceeds max_frequency_hz")
        if self.camera_position == self.look_at:
            raise ValueError("look_at: equals camera_position (no viewing direction)")
        return self


@config_model
class PoseNoiseConfig:
    """Noise of the recorded (measured) camera pose of a free camera: a right perturbation by a Gaussian twist."""

    sigma_t: Float = Field(0.0, ge=0.0, le=1.0, description="m")
    sigma_r_deg: Float = Field(0.0, ge=0.0, le=90.0)


@config_model
class CameraPathConfig:
    """``hemisphere``: a random walk on a sphere around ``target`` (world frame), looking at it: continuous
    (``angular_speed_deg``, ``smoothness_s``) or, with ``key_interval_s > 0``, through random keys every
    ``key_interval_s`` s (the authors' Blender camera: a key every 10 frames), each a step of exponentially
    distributed angle (mean ``key_step_deg``) in a uniformly random direction, joined by a C2 cubic spline.
    ``robot``: a camera on a Panda's flange (``robot``). ``file``: OpenCV camera poses ``T_wc`` (frames, 4, 4,
    metres) from an .npz/.h5 file (key ``T_wc``)."""

    kind: Literal[tuple(CAMERA_KINDS)] = "hemisphere"  # the registered kinds (synth.motion.cameras)
    radius: Float = Field(0.5, ge=0.05, le=10.0)
    target: Vec3 = Field((0.0, 0.0, 0.0), description="world point looked at (the table top is z = 0)")
    elevation_deg: tuple[FloatIn(5.0, 85.0), FloatIn(5.0, 85.0)] = Field((25.0, 75.0), description="[min, max]")
    angular_speed_deg: Float = Field(12.0, ge=0.0, le=180.0, description="typical speed along the sphere, deg/s")
    smoothness_s: Float = Field(0.6, ge=0.05, le=10.0, description="time scale of speed changes (bounds the "
                                "acceleration), s")
    key_interval_s: Float = Field(0.0, ge=0.0, le=100.0, description="s between random keys; 0 = the "
                                  "continuous smooth walk")
    key_step_deg: Float = Field(32.0, ge=0.0, le=90.0, description="mean angle between consecutive keys")
    robot: RobotConfig = Field(default_factory=RobotConfig)
    file: Path | None = Field(None, description="kind file: .npz or .h5 with T_wc")
    measured_noise: PoseNoiseConfig = Field(default_factory=PoseNoiseConfig)

    @model_validator(mode="after")
    def _consistent(self) -> CameraPathConfig:
        lo, hi = self.elevation_deg
        if lo > hi:
            raise ValueError(f"elevation_deg: lower bound {lo} exceeds upper bound {hi}")
        if self.kind == "file" and self.file is None:
            raise ValueError("kind: file needs 'file'")
        return self


@config_model
class CameraConfig:
    """The camera: its intrinsics and its path."""

    intrinsics: IntrinsicsConfig = Field(default_factory=IntrinsicsConfig)
    trajectory: CameraPathConfig = Field(default_factory=CameraPathConfig)


@config_model
class UserMeshConfig:
    """A user's own mesh (OBJ, PLY, STL, ... as trimesh reads it) added to the object pool. ``scale`` converts
    file units to metres (0.001 for millimetres). The mesh is re-centred on its bounding-box centre and written
    into the dataset's ``models/`` as ``obj_{obj_id:06d}.ply`` (mm), like any BOP model."""

    path: Path
    obj_id: Int = Field(100, ge=1, le=999999)
    name: Str = ""
    scale: Float = Field(1.0, ge=1e-6, le=1e3)
    rgba: RGBA = (0.7, 0.7, 0.7, 1.0)


@config_model
class DmpConfig:
    """Object motion on Cartesian DMPs between random SE(3) waypoints (``synth.motion.object_paths``). Gains and
    bases as in the paper (10 bases per dimension, alpha 25, beta 6.25, weights uniform in +-``weight_scale``);
    waypoint velocity magnitudes are uniform up to ``max_speed`` and ``max_angular_speed``; a segment leaving the
    workspace box by more than ``margin`` is redrawn."""

    n_basis: Int = Field(10, ge=1, le=100)
    alpha: Float = Field(25.0, ge=0.1, le=1000.0)
    beta: Float = Field(6.25, ge=0.01, le=1000.0)
    segment_s: Float = Field(20.0 / 3.0, ge=0.05, le=100.0, description="s per waypoint-to-waypoint segment "
                             "(authors: 200 frames)")
    weight_scale: Float = Field(500.0, ge=0.0, le=1e5)
    position_scale: Float = Field(0.25, ge=0.0, le=10.0, description="m per DMP weight unit / weight_scale "
                                  "(authors: 0.25)")
    rotation_scale: Float = Field(1.0, ge=0.0, le=10.0, description="rad per DMP weight unit / weight_scale "
                                  "(authors: 1, unscaled)")
    max_speed: Float = Field(0.05, ge=0.0, le=10.0, description="waypoint velocities, m/s")
    max_angular_speed: Float = Field(0.2, ge=0.0, le=50.0, description="rad/s")
    margin: Float = Field(0.15, ge=0.0, le=1.0, description="m a segment may leave the workspace before it is "
                          "redrawn")
    max_waypoint_rotation_deg: Float = Field(180.0, ge=0.0, le=180.0, description="orientation change between "
                                             "waypoints; 180 = independent uniformly random orientations")
    blend: Float = Field(0.2, ge=0.0, le=1.0, description="fraction of a segment over which its start "
                         "acceleration is blended from the previous segment's end (C2 waypoints); 0 = plain DMP "
                         "segments (C1: an acceleration kick)")


@config_model
class ObjectsConfig:
    """Which objects a scene has and how they move.

    ``ids`` are HOPE ids or names (or ``all``), plus the ids of ``meshes``; ``count`` is drawn uniformly in
    ``[min, max]`` from them with replacement. ``motion: static``: objects rest on the table in a square of side
    ``count x spacing`` (grown when they do not fit), on natural faces, with random yaw. ``motion: dmp``: each
    object follows its own DMP path inside ``workspace`` (world box, m); collisions between moving objects are
    ignored, as in the paper. ``motion: file``: ``trajectory_file`` (.npz/.h5) gives ``T_wo`` (frames, n, 4, 4)
    and ``obj_ids`` (n,)."""

    ids: Literal["all"] | tuple[ObjectRef, ...] = Field("all", description="'all' or a list of HOPE ids / names, "
                                                       "e.g. [1, Milk, 25]; [] = meshes only")
    count: tuple[IntIn(1, 50), IntIn(1, 50)] = Field((5, 10), description="[min, max] objects per scene")
    spacing: Float = Field(0.04, ge=0.005, le=1.0, description="static: side of the square per object, m")
    gap: Float = Field(0.005, ge=0.0, le=0.5, description="static: minimum gap between footprints, m")
    meshes: tuple[UserMeshConfig, ...] = ()
    motion: Literal["static", "dmp", "file"] = "static"
    workspace: tuple[Vec3, Vec3] = Field(((-0.25, -0.25, 0.3), (0.25, 0.25, 0.8)), description="dmp: [min, max] "
                                         "corners of the world box, m")
    dmp: DmpConfig = Field(default_factory=DmpConfig)
    trajectory_file: Path | None = Field(None, description="motion file: .npz or .h5 with T_wo and obj_ids")

    @model_validator(mode="after")
    def _consistent(self) -> ObjectsConfig:
        if self.count[0] > self.count[1]:
            raise ValueError(f"count: min {self.count[0]} exceeds max {self.count[1]}")
        if isinstance(self.ids, tuple) and not self.ids and not self.meshes:
            raise ValueError("ids: empty list")
        if any(lo >= hi for lo, hi in zip(*self.workspace, strict=True)):
            raise ValueError("workspace: each min must be below its max")
        if self.motion == "file" and self.trajectory_file is None:
            raise ValueError("motion: file needs 'trajectory_file'")
        return self


@config_model
class BlurConfig:
    """Motion blur on a random ``fraction`` of frames: the mean of ``subframes`` renders spread over
    ``exposure_s`` centred on the frame time (ground truth is at mid-exposure, the frame time; scene_extra.h5
    records ``blurred`` and ``exposure_s`` per frame)."""

    fraction: Float = Field(0.0, ge=0.0, le=1.0)
    exposure_s: Float = Field(0.02, ge=0.0, le=1.0)
    subframes: Int = Field(8, ge=2, le=64)


@config_model
class OccluderConfig:
    """Uniform-colour boxes (scenery, never GT targets: they lower the ``visib_fract`` of what they hide).
    ``frame: camera``: held ``distance`` m in front of the camera, centred at ``offset`` (m, camera x/y) plus a
    random shift up to ``jitter`` m, so that they cover the same part of the image (the paper's black rectangle
    over the frame centre). ``frame: world``: at a random point of ``scene.objects.workspace``. Each occluder is
    present over one interval per entry of ``intervals`` (s), or, when that is empty, over one random interval of
    ``duration_s``."""

    count: Int = Field(0, ge=0, le=20)
    frame: Literal["camera", "world"] = "camera"
    half_size: tuple[FloatIn(0.001, 5.0), FloatIn(0.001, 5.0), FloatIn(0.001, 5.0)] = (0.04, 0.03, 0.005)
    distance: Float = Field(0.3, ge=0.02, le=10.0)
    offset: tuple[Float, Float] = (0.0, 0.0)
    jitter: Float = Field(0.03, ge=0.0, le=1.0)
    rgba: RGBA = (0.05, 0.05, 0.05, 1.0)
    intervals: tuple[tuple[Float, Float], ...] = Field((), description="[[start_s, end_s], ...]; empty = one "
                                                       "random interval of duration_s")
    duration_s: tuple[FloatIn(0.0, 1e5), FloatIn(0.0, 1e5)] = Field((1.0, 3.0), description="[min, max]")

    @model_validator(mode="after")
    def _consistent(self) -> OccluderConfig:
        for i, (start, end) in enumerate(self.intervals):
            if end < start:
                raise ValueError(f"intervals[{i}]: ends ({end}) before it starts ({start})")
        if self.duration_s[0] > self.duration_s[1]:
            raise ValueError(f"duration_s: min {self.duration_s[0]} exceeds max {self.duration_s[1]}")
        return self


@config_model
class LightingConfig:
    """Off by default (the paper's fixed lights); ``randomize`` draws, per scene, ``count`` directional lights
    with random directions from above, intensities in ``intensity`` and colours ``color_jitter`` away from white.
    Each randomised feature draws from its own random stream, so switching one on does not change the others."""

    randomize: Bool = False
    count: Int = Field(2, ge=1, le=8)
    intensity: tuple[FloatIn(0.0, 2.0), FloatIn(0.0, 2.0)] = Field((0.3, 0.8), description="[min, max]")
    color_jitter: Float = Field(0.2, ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _consistent(self) -> LightingConfig:
        if self.intensity[0] > self.intensity[1]:
            raise ValueError(f"intensity: min {self.intensity[0]} exceeds max {self.intensity[1]}")
        return self


@config_model
class TexturesConfig:
    """Off by default; ``randomize_table`` draws a table colour and pattern per scene, ``randomize_background``
    a background colour gradient (otherwise black)."""

    randomize_table: Bool = False
    randomize_background: Bool = False


@config_model
class RenderConfig:
    """Rendering. ``depth_scale``'s uint16 range (65535 x depth_scale mm) must reach the farthest object the
    camera path can see (checked before anything is written)."""

    backend: Literal["auto", "egl", "osmesa"] = "auto"
    shadows: Bool = Field(False, description="shadow maps cost 2-4x in speed on CPU")
    depth_scale: Float = Field(0.1, ge=1e-3, le=10.0, description="depth_mm = png value x depth_scale")
    ambient: Float = Field(0.35, ge=0.0, le=1.0)


@config_model
class SensorConfig:
    """An imperfect camera (``synth.camera_noise``), off by default (the paper's datasets: a perfect camera).
    RGB: per-frame exposure gain (log-normal, ``exposure_jitter`` std of its log) and white balance (per-channel,
    ``white_balance_jitter``), then shot noise (variance ``shot_noise`` x signal, 8-bit units) and read noise.
    Depth like an active-stereo RealSense D435: disparity ``focal_px x baseline_m / z`` with noise
    ``disparity_sigma_px`` (depth sigma ~ z^2: ~4 mm at 1 m with the defaults) quantised to
    ``disparity_step_px``; holes near depth edges (jumps over ``edge_rel`` of the distance, ``edge_px`` wide,
    each pixel with ``edge_hole_prob``) and on dark surfaces (grey below ``dark_level``, ``dark_hole_prob``).
    Drawn per frame from the dataset seed, scene and frame."""

    enabled: Bool = False
    exposure_jitter: Float = Field(0.15, ge=0.0, le=2.0)
    white_balance_jitter: Float = Field(0.05, ge=0.0, le=1.0)
    shot_noise: Float = Field(0.25, ge=0.0, le=50.0, description="variance per unit of signal (8-bit units)")
    read_noise: Float = Field(1.5, ge=0.0, le=50.0, description="std, 8-bit units")
    focal_px: Float = Field(385.0, ge=1.0, le=1e5, description="the depth camera's focal length, px")
    baseline_m: Float = Field(0.05, ge=0.001, le=1.0, description="stereo baseline, m")
    disparity_sigma_px: Float = Field(0.08, ge=0.0, le=5.0)
    disparity_step_px: Float = Field(0.03125, ge=0.0, le=1.0, description="1/32 px; 0: not quantised")
    edge_rel: Float = Field(0.03, ge=0.0, le=1.0)
    edge_px: Int = Field(2, ge=0, le=20)
    edge_hole_prob: Float = Field(0.6, ge=0.0, le=1.0)
    dark_level: Float = Field(25.0, ge=0.0, le=255.0, description="grey level (0-255) of the clean render")
    dark_hole_prob: Float = Field(0.7, ge=0.0, le=1.0)


@config_model
class SceneConfig:
    """One scene: its length, objects, camera and appearance."""

    frames: Int = Field(351, ge=1, le=100000)
    fps: Float = Field(DEFAULT_FPS, ge=0.1, le=1000.0)
    objects: ObjectsConfig = Field(default_factory=ObjectsConfig)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    render: RenderConfig = Field(default_factory=RenderConfig)
    blur: BlurConfig = Field(default_factory=BlurConfig)
    occluders: OccluderConfig = Field(default_factory=OccluderConfig)
    lighting: LightingConfig = Field(default_factory=LightingConfig)
    textures: TexturesConfig = Field(default_factory=TexturesConfig)
    sensor: SensorConfig = Field(default_factory=SensorConfig)

    @model_validator(mode="after")
    def _occluders_appear(self) -> SceneConfig:
        times = np.arange(self.frames) / self.fps  # the frame times of synth.plan
        for i, (start, end) in enumerate(self.occluders.intervals):
            if not np.any((times >= start) & (times <= end)):  # the occluder would never appear
                raise ValueError(f"occluders.intervals[{i}]: [{start}, {end}] s holds no frame time (frames at "
                                 f"0 to {times[-1]:.4g} s)")
        return self


@config_model
class DatasetConfig:
    """A whole dataset: ``scenes`` scenes (ids 0..scenes-1), all drawn from ``seed`` (scene k:
    ``SeedSequence(seed, spawn_key=(k,))``)."""

    name: Str = Field("SynthHOPE", description="dataset name (no '_': BOP results file names use it)")
    split: Str = Field("test", description="a folder name (test, val, ...)")
    scenes: Int = Field(10, ge=1, le=100000)
    seed: Int = Field(0, ge=0, le=2**63 - 1)
    models_dir: Path | None = Field(None, description="a BOP models/ folder (e.g. the official HOPE models); "
                                    "null = bundled stand-ins")
    symmetries: Literal["none", "geometric"] = Field("none", description="which models_info goes into "
                                                     "DATASET/models/")
    targets_visib_min: Float = Field(0.1, ge=0.0, le=1.0, description="visib_fract threshold of "
                                     "test_targets_bop19.json")
    scene: SceneConfig = Field(default_factory=SceneConfig)

    @model_validator(mode="after")
    def _file_names(self) -> DatasetConfig:
        if "_" in self.name or not self.name:
            raise ValueError(f"name: '{self.name}' must be non-empty without '_' (BOP results file names)")
        if not self.split or self.split in (".", "..") or any(c in self.split for c in "/\\"):
            raise ValueError(f"split: '{self.split}' must be a folder name (test, val, ...)")
        return self


def config_from_dict(data: dict, source: str = "<config>") -> DatasetConfig:
    """Validate a plain dict; errors read ``SOURCE: key.path: problem``."""
    return validate(DatasetConfig, data, source)


def load_config(path: Path | None, overrides: list[str] | tuple[str, ...] = ()) -> DatasetConfig:
    """Load a YAML config (``None`` = all defaults) with ``key=value`` overrides applied on top."""
    cfg = load_model(DatasetConfig, path, overrides)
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
    """Plain data of a dataset config (as dataset_config.yaml and the fingerprint store it). A perfect camera
    (``scene.sensor`` at its defaults) is left out, so datasets without one keep their files byte for byte."""
    d = to_dict(cfg)
    if cfg.scene.sensor == SensorConfig():
        d["scene"].pop("sensor", None)
    return d
