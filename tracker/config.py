"""Tracker configuration: frozen config models (``posecore.config``), loaded and validated in one place (presets +
user YAML), with their bounds and choices.

Units: metres, radians, seconds. Noise densities are variances per unit time as named in each field. Every
number is finite and >= 0 unless its bounds say more.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from pydantic import Field

from posecore.config import Bool, Float, Int, Str, config_model, load_model
from posecore.config import merge as _merge
from posecore.errors import ConfigError
from posecore.resources import first_comment_line, package_path

PRESETS_DIR = package_path("tracker", "presets")

# The motion models the tracker knows; a new one is one more name here (and its model in the tracker).
MotionModelName = Literal["constant_pose", "constant_velocity", "constant_acceleration"]


# m: a detection matches the GT instance of its label nearer than this (tracker fit-covariance's matching)
MATCH_GATE_M = 0.15


@config_model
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

    xy_a: Float = Field(2.6e-3, ge=0.0)
    xy_b: Float = Field(2.0e-5, ge=0.0)
    z_a: Float = Field(2.2e-2, ge=0.0)
    z_b: Float = Field(1.5e-5, ge=0.0)
    rot_a: Float = Field(0.14, ge=0.0)
    rot_b: Float = Field(3.7e-5, ge=0.0)
    min_sigma_t: Float = Field(1.0e-4, ge=0.0)
    min_sigma_r: Float = Field(1.0e-4, ge=0.0)
    translation: Literal["decoupled", "isotropic"] = "decoupled"
    pixel_dependent: Bool = True
    constant_n_px: Float = Field(10000.0, ge=0.0)
    frame: Literal["cprime", "camera"] = "cprime"


@config_model
class CameraConfig:
    """Sigmas of the measured camera pose (robot kinematics), right perturbation in the camera frame."""

    sigma_t: Float = Field(5.0e-4, ge=0.0)
    sigma_r: Float = Field(5.0e-4, ge=0.0)


@config_model
class MotionConfig:
    """Motion model. ``model``: a name in ``tracker.motion_models.MOTION_MODELS`` (``constant_pose``,
    ``constant_velocity``, ``constant_acceleration``).

    constant_pose: pose random walk, covariance diag(pose_noise_r x3, pose_noise_t x3) * dt (rad^2/s, m^2/s).
    constant_velocity: the body twist [omega; v] (rad/s, m/s, object frame) is in the state; white noise on
    acceleration with intensity accel_noise_r / accel_noise_t (rad^2/s^3, m^2/s^3: the velocity random walk,
    twist covariance growing by accel_noise * dt); the pose follows by integration, T_k = T_{k-1} Exp(V dt), with
    the integrated noise accel_noise * dt^3 / 3 (GTSAM's WNOA motion prior; never a stiff constraint).
    pose_noise_* is not used by constant_velocity. ``init_velocity_sigma_*``: prior on a new track's twist
    (rad/s, m/s). ``min_dt``: floor on dt (s) so repeated stamps cannot make a zero covariance.
    constant_acceleration: the twist and its rate (rad/s^2, m/s^2) are in the state; white noise on jerk with
    intensity jerk_noise_r / jerk_noise_t (rad^2/s^5, m^2/s^5: the twist-rate random walk);
    ``init_twist_rate_sigma_*``: prior on a new track's twist rate (rad/s^2, m/s^2).
    """

    model: MotionModelName = "constant_pose"
    pose_noise_t: Float = Field(1.0e-8, ge=0.0)
    pose_noise_r: Float = Field(1.0e-7, ge=0.0)
    accel_noise_t: Float = Field(0.1, ge=0.0)
    accel_noise_r: Float = Field(1.0, ge=0.0)
    init_velocity_sigma_t: Float = Field(0.5, ge=0.0)
    init_velocity_sigma_r: Float = Field(2.0, ge=0.0)
    # constant_acceleration defaults from the measured motion of the paper's generator (docs/reference-facts.md
    # section 6: linear acceleration RMS 0.55 m/s^2, angular speed RMS 0.79 rad/s, changing over about a second)
    jerk_noise_t: Float = Field(0.3, ge=0.0)
    jerk_noise_r: Float = Field(3.0, ge=0.0)
    init_twist_rate_sigma_t: Float = Field(1.0, ge=0.0)
    init_twist_rate_sigma_r: Float = Field(3.0, ge=0.0)
    min_dt: Float = Field(1.0e-3, ge=0.0)


@config_model
class GraphConfig:
    """Fixed-lag smoother. ``horizon``: states kept per track (one state per associated measurement; 30 = 1 s
    at 30 fps without dropouts). ``marginalize``: true = proper marginalisation of states leaving the window
    (iSAM2 fixed-lag smoother); false = states leaving the window are forgotten (the paper's short-horizon
    baseline). ``reseed_every``: states after which a track's smoother is rebuilt from its current marginal,
    so memory stays bounded over hours. ``relinearize_threshold``: iSAM2 relinearises a variable whose linear
    step exceeds it (max-norm of the tangent step); ``relinearize_skip``: every how many updates of a track
    this check runs, over the newest ``relinearize_skip`` states (each track with its own phase, so that tracks
    do not relinearise together)."""

    horizon: Int = Field(30, ge=1)
    marginalize: Bool = True
    reseed_every: Int = Field(2000, ge=0)
    relinearize_threshold: Float = Field(0.01, ge=0.0)
    relinearize_skip: Int = Field(10, ge=1)


@config_model
class AssociationConfig:
    """Per-label gating. ``gate_t`` (m) and ``gate_r_deg`` (degrees): hard gates between the predicted track
    pose and the measurement; among gated tracks the Mahalanobis distance with the measurement covariance
    decides. ``assignment``: ``hungarian`` (globally optimal one-to-one) or ``greedy`` (nearest first).
    ``established_min_meas``: tracks with at least this many measurements are assigned first, and younger tracks
    only get the measurements they leave, so a young track started beside an established one (often from its
    own measurement after a miss) cannot take its measurements; 0 (the paper's) assigns all tracks at once."""

    gate_t: Float = Field(0.1, ge=0.0)
    gate_r_deg: Float = Field(10.0, ge=0.0)
    assignment: Literal["hungarian", "greedy"] = "hungarian"
    established_min_meas: Int = Field(0, ge=0)


@config_model
class TracksConfig:
    """Track life cycle and input limits. ``max_range`` (m): detections farther from the camera are rejected
    (counted): beyond any pose estimator's range, and the camera's rotation noise times the range would swamp
    the measurement."""

    max_unseen_s: Float = Field(1.0, ge=0.0)
    max_tracks: Int = Field(500, ge=0)
    max_detections_per_frame: Int = Field(200, ge=0)
    max_range: Float = Field(20.0, gt=0.0, description="m")


@config_model
class OutputConfig:
    """Confidence filter: ``tau_t`` (m^3) and ``tau_r`` (rad^3) bound sqrt(det) of the translation and rotation
    covariance blocks. ``suppress``: among confident same-label tracks closer than the bounding-sphere radius
    times ``suppress_radius_scale``, keep only one: the most confident (``suppress_prefer: confidence``, the
    paper's) or the one with the most measurements (``measurements``: the established track keeps the output
    when a young duplicate is briefly more confident, so the output's track id does not switch back and forth).
    ``hold_s`` (s): a track confident at its last measured state stays confident for up to ``hold_s`` after it
    while its detections are missed (pose extrapolated by the motion model), instead of turning off and on
    again, when it has at least ``hold_min_meas`` measurements; 0 (the paper's) lets the extrapolated covariance
    alone decide. ``min_meas``: a track is confident only once it has at least this many measurements (a
    confirmation count: most tracks started by a gross error end within a few frames, while their first states
    can already be under the thresholds); 0 (the paper's) confirms every track at once.
    ``suppress_line_of_sight`` (> 0, with ``suppress``): two confident same-label tracks also count as
    duplicates when the nearer one's centre lies within this many bounding-sphere radii of the line of sight
    through the farther one's (seen from the camera of the latest frame), whatever their distance along it: one
    would hide the other, and a gross depth error that started its own track sits on that line; 0 (the paper's)
    compares 3D distances only. See ``tracker.output.output_flags``."""

    tau_t: Float = Field(2.5e-5, ge=0.0)
    tau_r: Float = Field(1.2e-4, ge=0.0)
    suppress: Bool = True
    suppress_radius_scale: Float = Field(1.0, ge=0.0)
    # of two same-label duplicates, the one that keeps the output: the more confident (the paper's rule) or the
    # one with more measurements (an established track over a young one; results/stability.md)
    suppress_prefer: Literal["confidence", "measurements"] = "confidence"
    # a track confident at its last measurement stays valid this long (s) through missed detections (0: off)
    hold_s: Float = Field(0.0, ge=0.0)
    hold_min_meas: Int = Field(5, ge=0)  # only tracks with at least this many measurements are held
    # a track is confident only from this many measurements on (0: at once, the paper's rule)
    min_meas: Int = Field(0, ge=0)
    # same-label tracks on one line of sight (within this many radii of it) are duplicates too (0: off)
    suppress_line_of_sight: Float = Field(0.0, ge=0.0)


@config_model
class TrackerConfig:
    """Everything the tracker needs. ``method``: ``factor_graph`` or ``passthrough`` (per-frame estimates)."""

    name: Str = "default"
    method: Literal["factor_graph", "passthrough"] = "factor_graph"
    covariance: CovarianceConfig = Field(default_factory=CovarianceConfig)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    motion: MotionConfig = Field(default_factory=MotionConfig)
    graph: GraphConfig = Field(default_factory=GraphConfig)
    association: AssociationConfig = Field(default_factory=AssociationConfig)
    tracks: TracksConfig = Field(default_factory=TracksConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def merge(cfg: TrackerConfig, data: dict, source: str) -> TrackerConfig:
    """A new config with the values of ``data`` (nested dict as in the YAML) over ``cfg``."""
    return _merge(cfg, data, source)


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
    return load_model(TrackerConfig, path, base=TrackerConfig(name=name))


def config_changes(cfg: TrackerConfig, base: TrackerConfig | None = None) -> dict:
    """What ``cfg`` changes from ``base`` (default: the defaults), as nested plain data ({section: {key: value}}):
    a preset or tuned config file holds only this, so a changed default reaches it."""
    from posecore.config import to_dict

    new, old = to_dict(cfg), to_dict(base if base is not None else TrackerConfig())
    out: dict = {}
    for key, value in new.items():
        if key == "name" or value == old.get(key):
            continue
        if isinstance(value, dict):
            out[key] = {k: v for k, v in value.items() if v != old[key].get(k)}
        else:
            out[key] = value
    return out


def config_yaml(cfg: TrackerConfig, header: list[str] | tuple[str, ...] = (), full: bool = False) -> str:
    """``cfg`` as YAML under the comment ``header`` (paragraphs, wrapped; the first is the one-line description
    ``tracker presets`` shows): only what it changes from the defaults, or every key with ``full``. ``tracker run
    --config`` reads it back to the same config, float for float."""
    import textwrap

    import yaml

    from posecore.config import to_dict

    data = to_dict(cfg) if full else config_changes(cfg)
    data.pop("name", None)
    lines = [f"# {ln}" for par in header for ln in (textwrap.wrap(par, 114, break_on_hyphens=False) or [""])]
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=False) if data else ""
    return "\n".join(lines) + ("\n" if lines else "") + body


def load_config(path: Path | None = None, preset: str | None = None,
                overrides: list[str] | tuple[str, ...] = ()) -> TrackerConfig:
    """Defaults, then the preset (if any), then the YAML file ``path`` (if any), then ``key.path=value``
    overrides."""
    base = load_preset(preset) if preset else TrackerConfig()
    if path is None and not overrides:
        return base
    return load_model(TrackerConfig, Path(path) if path is not None else None, overrides, base=base)
