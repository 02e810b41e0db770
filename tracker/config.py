"""Tracker configuration: frozen dataclasses, loaded and validated in one place (presets + user YAML).

Units: metres, radians, seconds. Noise densities are variances per unit time as named in each field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from posebop.errors import UserError
from posebop.resources import first_comment_line, package_path

PRESETS_DIR = package_path("tracker", "presets")


class ConfigError(UserError):
    """A configuration file or value is wrong; the message names the file and the key."""


@dataclass(frozen=True)
class CovarianceConfig:
    """Measurement covariance model of the paper: sigma(n_px) = a * exp(-b * n_px).

    ``xy``/``z``: translation sigmas (m) across / along the camera-to-object ray (frame C'); ``rot``: isotropic
    rotation sigma (rad) in the object frame. Defaults: the paper's fit on HOPE-Video. ``min_sigma_t`` /
    ``min_sigma_r`` floor the sigmas so that huge pixel counts cannot make a stiff factor.

    Ablation switches (the paper's covariance-model table): ``translation``: ``decoupled`` (xy across, z along)
    or ``isotropic`` (one sigma, the RMS of the three); ``pixel_dependent``: false = the sigmas at the fixed
    pixel count ``constant_n_px``; ``frame``: ``cprime`` (z along the camera-to-object ray) or ``camera`` (z
    along the optical axis).
    """

    xy_a: float = 2.6e-3
    xy_b: float = 2.0e-5
    z_a: float = 2.2e-2
    z_b: float = 1.5e-5
    rot_a: float = 0.14
    rot_b: float = 3.7e-5
    min_sigma_t: float = 1.0e-4
    min_sigma_r: float = 1.0e-4
    translation: str = "decoupled"
    pixel_dependent: bool = True
    constant_n_px: float = 10000.0
    frame: str = "cprime"


@dataclass(frozen=True)
class CameraConfig:
    """Sigmas of the measured camera pose (robot kinematics), right perturbation in the camera frame."""

    sigma_t: float = 5.0e-4
    sigma_r: float = 5.0e-4


@dataclass(frozen=True)
class MotionConfig:
    """Motion model. ``model``: ``constant_pose`` or ``constant_velocity``.

    constant_pose: pose random walk, covariance diag(pose_noise_r x3, pose_noise_t x3) * dt (rad^2/s, m^2/s).
    constant_velocity: the body twist [omega; v] (rad/s, m/s, object frame) is in the state; white noise on
    acceleration with intensity accel_noise_r / accel_noise_t (rad^2/s^3, m^2/s^3: the velocity random walk,
    twist covariance growing by accel_noise * dt); the pose follows by integration, T_k = T_{k-1} Exp(V dt), with
    the integrated noise accel_noise * dt^3 / 3 (GTSAM's WNOA motion prior; never a stiff constraint).
    pose_noise_* is not used by constant_velocity. ``init_velocity_sigma_*``: prior on a new track's twist
    (rad/s, m/s). ``min_dt``: floor on dt (s) so repeated stamps cannot make a zero covariance.
    """

    model: str = "constant_pose"
    pose_noise_t: float = 1.0e-8
    pose_noise_r: float = 1.0e-7
    accel_noise_t: float = 0.1
    accel_noise_r: float = 1.0
    init_velocity_sigma_t: float = 0.5
    init_velocity_sigma_r: float = 2.0
    min_dt: float = 1.0e-3


@dataclass(frozen=True)
class GraphConfig:
    """Fixed-lag smoother. ``horizon``: states kept per track (one state per associated measurement; 30 = 1 s
    at 30 fps without dropouts). ``marginalize``: true = proper marginalisation of states leaving the window
    (iSAM2 fixed-lag smoother); false = states leaving the window are forgotten (the paper's short-horizon
    baseline). ``reseed_every``: states after which a track's smoother is rebuilt from its current marginal,
    so memory stays bounded over hours. ``relinearize_threshold``: iSAM2 relinearises a variable whose linear
    step exceeds it (max-norm of the tangent step); ``relinearize_skip``: every how many updates of a track
    this check runs, over the newest ``relinearize_skip`` states (each track with its own phase, so that tracks
    do not relinearise together)."""

    horizon: int = 30
    marginalize: bool = True
    reseed_every: int = 2000
    relinearize_threshold: float = 0.01
    relinearize_skip: int = 10


@dataclass(frozen=True)
class AssociationConfig:
    """Per-label gating. ``gate_t`` (m) and ``gate_r_deg`` (degrees): hard gates between the predicted track
    pose and the measurement; among gated tracks the Mahalanobis distance with the measurement covariance
    decides. ``assignment``: ``hungarian`` (globally optimal one-to-one) or ``greedy`` (nearest first)."""

    gate_t: float = 0.1
    gate_r_deg: float = 10.0
    assignment: str = "hungarian"


@dataclass(frozen=True)
class TracksConfig:
    """Track life cycle and input limits. ``max_range`` (m): detections farther from the camera are rejected
    (counted): beyond any pose estimator's range, and the camera's rotation noise times the range would swamp
    the measurement."""

    max_unseen_s: float = 1.0
    max_tracks: int = 500
    max_detections_per_frame: int = 200
    max_range: float = 20.0


@dataclass(frozen=True)
class OutputConfig:
    """Confidence filter: ``tau_t`` (m^3) and ``tau_r`` (rad^3) bound sqrt(det) of the translation and rotation
    covariance blocks. ``suppress``: among confident same-label tracks closer than the bounding-sphere radius
    times ``suppress_radius_scale``, keep only the most confident."""

    tau_t: float = 2.5e-5
    tau_r: float = 1.2e-4
    suppress: bool = True
    suppress_radius_scale: float = 1.0


@dataclass(frozen=True)
class TrackerConfig:
    """Everything the tracker needs. ``method``: ``factor_graph`` or ``passthrough`` (per-frame estimates)."""

    name: str = "default"
    method: str = "factor_graph"
    covariance: CovarianceConfig = field(default_factory=CovarianceConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    tracks: TracksConfig = field(default_factory=TracksConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def __post_init__(self) -> None:
        validate(self)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_CHOICES = {
    ("method",): ("factor_graph", "passthrough"),
    ("motion", "model"): ("constant_pose", "constant_velocity"),
    ("association", "assignment"): ("hungarian", "greedy"),
    ("covariance", "translation"): ("decoupled", "isotropic"),
    ("covariance", "frame"): ("cprime", "camera"),
}


def validate(cfg: TrackerConfig, source: str = "<config>") -> None:
    """Check choices and positivity; raises ConfigError naming the key."""
    for path, choices in _CHOICES.items():
        obj: Any = cfg
        for p in path:
            obj = getattr(obj, p)
        if obj not in choices:
            raise ConfigError(f"{source}: '{'.'.join(path)}' must be one of {choices}, got {obj!r}")
    for section in ("covariance", "camera", "motion", "graph", "association", "tracks", "output"):
        sub = getattr(cfg, section)
        for f in dataclasses.fields(sub):
            v = getattr(sub, f.name)
            if isinstance(v, bool) or isinstance(v, str):
                continue
            if not math.isfinite(v) or v < 0:
                raise ConfigError(f"{source}: '{section}.{f.name}' must be a finite number >= 0, got {v!r}")
    if cfg.graph.horizon < 1:
        raise ConfigError(f"{source}: 'graph.horizon' must be >= 1")
    if cfg.graph.relinearize_skip < 1:
        raise ConfigError(f"{source}: 'graph.relinearize_skip' must be >= 1")
    if cfg.tracks.max_range <= 0:
        raise ConfigError(f"{source}: 'tracks.max_range' must be > 0 (m)")


def _coerce(value: Any, default: Any, key: str, source: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    raise ConfigError(f"{source}: '{key}': unsupported type")


def merge(cfg: TrackerConfig, data: dict, source: str) -> TrackerConfig:
    """A new config with the values of ``data`` (nested dict as in the YAML) over ``cfg``."""
    if data is None:
        return cfg
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping")
    top: dict[str, Any] = {}
    for key, value in data.items():
        if key not in {f.name for f in dataclasses.fields(cfg)}:
            raise ConfigError(f"{source}: unknown key '{key}'")
        current = getattr(cfg, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{key}' must be a mapping")
            names = {f.name for f in dataclasses.fields(current)}
            sub = {}
            for k, v in value.items():
                if k not in names:
                    raise ConfigError(f"{source}: unknown key '{key}.{k}'")
                sub[k] = _coerce(v, getattr(current, k), f"{key}.{k}", source)
            top[key] = dataclasses.replace(current, **sub)
        else:
            top[key] = _coerce(value, current, key, source)
    try:
        return dataclasses.replace(cfg, **top)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def _read_yaml(path: Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: file is missing")
    try:
        return yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc


def preset_names() -> list[str]:
    """Names of the presets shipped in ``tracker/presets``."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.yaml"))


def preset_description(name: str) -> str:
    """The one-line description of a shipped preset: the first comment line of its file."""
    path = PRESETS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown preset '{name}'; available: {', '.join(preset_names())}")
    return first_comment_line(path)


def load_preset(name: str) -> TrackerConfig:
    """The preset ``name`` (file ``tracker/presets/NAME.yaml``) over the defaults."""
    path = PRESETS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown preset '{name}'; available: {', '.join(preset_names())}")
    return merge(TrackerConfig(name=name), _read_yaml(path), str(path))


def load_config(path: Path | None = None, preset: str | None = None) -> TrackerConfig:
    """Defaults, then the preset (if any), then the YAML file ``path`` (if any)."""
    cfg = load_preset(preset) if preset else TrackerConfig()
    if path is not None:
        cfg = merge(cfg, _read_yaml(Path(path)), str(path))
    return cfg
