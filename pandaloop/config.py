"""The closed-loop scenario: one validated, frozen config (``posecore.config``), loaded from YAML with
``FILE:LINE: key: problem`` errors. Units: metres, seconds, radians unless a key says ``_deg``; positions in the
world frame of ``synth`` (table top ``z = 0``, robot base ``panda_link0`` at ``robot.base_xyz``)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from pandaloop.strategies import STRATEGIES
from posebop.layout import DEFAULT_FPS
from posecore.config import Bool, Float, FloatIn, Int, Str, config_model, load_model
from posecore.resources import package_path
from synth.api import DmpConfig

Vec3 = tuple[Float, Float, Float]
CONFIGS_DIR = package_path("pandaloop", "configs")
VARIANTS = tuple(STRATEGIES)  # the reference strategies, by name
Variant = Literal[VARIANTS]


@config_model
class FrankaLimits:
    """libfranka's published limits (``franka/rate_limiting.h``, the Panda's datasheet), applied to the torque
    command as a real Panda does: the rate limiter (``limitRate``, on by default in libfranka) clamps each
    joint's commanded torque to within ``torque_rate * dt`` of the previous command, then the torque is clipped
    at ``torque``. A joint faster than ``joint_velocity`` is a reflex on a real Panda (the robot stops), as is a
    command that stays at the rate limit for ``sustained_rate_limit_s`` (it is no longer what the controller
    asked for); the simulation runs on and marks the run."""

    rate_limit: Bool = Field(True, description="apply limitRate to the torque command (libfranka's default)")
    torque_rate: Float = Field(1000.0, gt=0.0, le=1e6, description="kMaxTorqueRate, N m/s per joint")
    torque: tuple[Float, Float, Float, Float, Float, Float, Float] = Field(
        (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0), description="tau_max per joint, N m")
    joint_velocity: tuple[Float, Float, Float, Float, Float, Float, Float] = Field(
        (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61), description="dq_max per joint, rad/s")
    sustained_rate_limit_s: Float = Field(0.05, ge=0.0, le=10.0, description="a joint's command at the rate "
                                          "limit this long in a row marks the run as one a real robot would "
                                          "not have followed")


@config_model
class JumpLimiterConfig:
    """The per-frame baseline a user would write without a tracker (``per_frame_limited``): a new estimate more
    than ``max_jump_t`` / ``max_jump_deg`` (grown by ``grow_t`` / ``grow_deg`` per second since the last accepted
    one, the object's possible motion meanwhile) from the current reference target is rejected, unless
    ``reinit_after`` estimates in a row agree with each other (then the newest is taken: the object did move);
    the accepted ones are low-passed (``alpha`` of the way from the old target to the new estimate)."""

    max_jump_t: Float = Field(0.05, gt=0.0, le=10.0, description="m")
    max_jump_deg: Float = Field(20.0, gt=0.0, le=180.0, description="deg")
    grow_t: Float = Field(0.1, ge=0.0, le=10.0, description="m/s")
    grow_deg: Float = Field(20.0, ge=0.0, le=1000.0, description="deg/s")
    reinit_after: Int = Field(3, ge=1, le=100, description="rejected estimates in a row, within the jump limit "
                              "of each other, that replace the reference")
    alpha: Float = Field(0.5, gt=0.0, le=1.0, description="low-pass weight of an accepted estimate")
    blend_s: Float = Field(0.2, ge=0.0, le=10.0, description="each new target is reached by a smooth blend over "
                           "this long (zero velocity at both ends) instead of a step; 0: a step. The estimate period")


@config_model
class PandaConfig:
    """The simulated Panda: base placement, hand-eye transform and the noise of what the robot reports."""

    base_xyz: Vec3 = Field((-0.6, 0.0, 0.0), description="robot base (panda_link0) in the world")
    base_yaw_deg: Float = Field(0.0, description="base yaw; 0: its x axis points at the table centre")
    hand_eye_xyz: Vec3 = Field((0.05, 0.0, 0.04), description="camera offset in the flange (panda_hand) frame; "
                               "the camera looks along the hand's z axis (synth.motion.robot.hand_eye_transform)")
    joint_noise: Float = Field(2e-4, ge=0.0, le=0.1, description="std of each joint encoder reading used for the "
                               "camera pose, rad")
    hand_eye_sigma_t: Float = Field(0.001, ge=0.0, le=0.1, description="std of the hand-eye calibration error "
                                    "per axis, m (drawn once per run)")
    hand_eye_sigma_r_deg: Float = Field(0.1, ge=0.0, le=10.0, description="std of the hand-eye calibration error "
                                        "per axis, deg")
    armature: Float = Field(0.1, ge=0.0, le=10.0, description="reflected motor inertia per joint, kg m^2 "
                            "(not in the URDF; the real Panda's is of this order)")
    joint_damping: Float = Field(0.1, ge=0.0, le=100.0, description="viscous joint friction, N m s/rad")
    joint_limit_margin_deg: Float = Field(1.0, ge=0.0, le=20.0, description="a joint this close to its limit "
                                          "stops the run (unstable loop)")
    torque_saturation_s: Float = Field(0.1, ge=0.0, le=10.0, description="a torque command saturated at the "
                                       "Panda's effort limit this long in a row stops the run")
    limits: FrankaLimits = Field(FrankaLimits(), description="libfranka's limits, applied to the commanded "
                                 "torque")


@config_model
class ControllerConfig:
    """Cartesian impedance control of the flange towards ``T_wo_ref T_oc_desired T_cf`` at ``rate_hz``:
    ``tau = J^T (K e - D v) + N (k_ns (q_0 - q) - d_ns qdot) + h(q, qdot)`` (``h``: gravity and Coriolis),
    ``e = [p_des - p; log(R_des R^T)]`` in the world frame, saturated at ``max_error_t`` / ``max_error_r`` as
    Franka's examples bound the wrench, ``N`` the dynamically consistent null-space projector."""

    rate_hz: Float = Field(1000.0, ge=100.0, le=10000.0, description="physics and control rate")
    stiffness_t: Float = Field(600.0, gt=0.0, le=1e6, description="N/m")
    stiffness_r: Float = Field(40.0, gt=0.0, le=1e5, description="N m/rad")
    damping_ratio: Float = Field(1.0, ge=0.0, le=10.0, description="D = 2 ratio sqrt(K Lambda) per axis, with the "
                                 "task-space inertia Lambda's diagonal")
    nullspace_stiffness: Float = Field(5.0, ge=0.0, le=1000.0, description="N m/rad towards the start posture")
    max_error_t: Float = Field(0.05, gt=0.0, le=10.0, description="m")
    max_error_r: Float = Field(0.15, gt=0.0, le=3.15, description="rad")


@config_model
class TargetConfig:
    """The tracked box on a DMP path and the relative camera pose the robot keeps to it."""

    label: Str = Field("MacaroniAndCheese", description="the tracked object: HOPE name or obj_id (as text)")
    workspace: tuple[Vec3, Vec3] = Field(((0.0, -0.12, 0.2), (0.15, 0.12, 0.35)),
                                         description="box the DMP waypoints are drawn in, [[min], [max]] m")
    dmp: DmpConfig = Field(DmpConfig(segment_s=5.0, max_speed=0.04, max_angular_speed=0.05, margin=0.05,
                                     rotation_scale=0.1, max_waypoint_rotation_deg=15.0),
                           description="the DMP path (synth.motion.object_paths); SynthHOPEDynamic's speeds")
    standoff: Float = Field(0.35, gt=0.05, le=2.0, description="camera-to-object distance kept, m")
    view_from: Vec3 = Field((-0.6, 0.0, 1.0), description="direction from the object to the camera at t = 0 "
                            "(world); the desired relative pose T_oc is fixed in the object frame from there")
    aim_offset: Vec3 = Field((0.0, 0.0, 0.0), description="the camera looks at the object centre plus this (world, "
                             "at t = 0), m")


@config_model
class OcclusionPhase:
    """The sheet slides in over ``slide_s``, covers ``cover`` of the target (1 = fully hidden) from ``start`` to
    ``end`` (s), and slides out over ``slide_s``."""

    start: Float = Field(ge=0.0)
    end: Float = Field(ge=0.0)
    cover: Float = Field(1.0, ge=0.0, le=1.0)
    slide_s: Float = Field(0.3, ge=0.0, le=10.0)

    @model_validator(mode="after")
    def _order(self) -> OcclusionPhase:
        if self.end <= self.start:
            raise ValueError("end: must be after start")
        return self


@config_model
class OccluderConfig:
    """A sheet (thin box) held between the camera and the target, ``distance`` from the target along the line
    to the camera, sliding along the camera's image x axis."""

    size: tuple[FloatIn(0.01, 2.0), FloatIn(0.01, 2.0)] = Field((0.3, 0.3), description="sheet width, height, m")
    distance: Float = Field(0.15, gt=0.0, le=2.0, description="m from the target towards the camera")
    rgba: tuple[FloatIn(0.0, 1.0), FloatIn(0.0, 1.0), FloatIn(0.0, 1.0), FloatIn(0.0, 1.0)] = (0.92, 0.92, 0.88, 1.0)
    phases: tuple[OcclusionPhase, ...] = Field((OcclusionPhase(start=8.0, end=10.0, cover=1.0),
                                                OcclusionPhase(start=14.0, end=15.5, cover=0.5)))


@config_model
class CameraConfig:
    """The hand camera (pinhole, square pixels, principal point at the centre) and the external view."""

    width: Int = Field(320, ge=16, le=1920)
    height: Int = Field(240, ge=16, le=1080)
    fov_y_deg: Float = Field(42.0, gt=5.0, lt=150.0, description="vertical field of view")
    fps: Float = Field(DEFAULT_FPS, gt=0.0, le=240.0, description="hand camera rate (the paper's camera: 60)")
    exposure_s: Float = Field(0.008, ge=0.0, le=0.1, description="exposure, for the estimator's blur input")
    external_fps: Float = Field(10.0, gt=0.0, le=240.0, description="rate of the external view of the robot")
    external_position: Vec3 = Field((0.5, -1.1, 0.9), description="external camera position, looking at the "
                                    "midpoint of the robot base and the target workspace")


@config_model
class EstimatorConfig:
    """The per-frame estimator in the loop: the calibrated simulator (``synth.measure``) on what the camera sees."""

    profile: Str = Field("cosypose", description="bundled estimator profile name or YAML path")
    rate_hz: Float = Field(5.0, gt=0.0, le=240.0, description="estimates per second (on the newest image)")
    latency: Float = Field(0.15, ge=0.0, le=5.0, description="s from an image to its estimates' arrival")


@config_model
class RobotRunConfig:
    """A closed-loop scenario (``pandaloop run``): three runs with the same seed, the controller's reference from the
    per-frame estimates, from the tracker's 1 kHz prediction, and from the ground truth."""

    seed: Int = Field(0, ge=0)
    duration: Float = Field(20.0, gt=0.0, le=600.0, description="simulated seconds")
    variants: tuple[Variant, ...] = Field(VARIANTS, min_length=1)
    distractors: tuple[Str, ...] = Field(("Ketchup", "Popcorn", "Mustard"), description="HOPE names (or ids) "
                                         "resting on the table under the target's workspace")
    tracker_preset: Str = Field("authors-const-velocity-recall", description="tracker preset (tracker presets): "
                                "the paper's constant-velocity values, which do not move when the dataset presets "
                                "are tuned again; it, tracker_set, tracker_hold_sigma_t and reference_blend_s were "
                                "chosen on training seeds (results/robot_training.md)")
    tracker_set: tuple[Str, ...] = Field(("association.gate_r_deg=20", "output.tau_t=3e-4", "output.tau_r=0.02",
                                          "tracks.max_unseen_s=2.5"),
                                         description="key=value overrides of the preset; the default widens the "
                                         "rotation gate to 20 deg (the estimator's view-locked rotation errors on "
                                         "the box reach 10-20 deg), loosens the confidence thresholds tuned on 30 "
                                         "fps video for 5 Hz estimates arriving 0.15 s late and keeps an unseen "
                                         "track for 2.5 s (through the occlusion)")
    tracker_process: Literal["inline", "worker"] = Field("inline", description="where the tracker's update runs: "
                                                          "inline (in the loop's process, when its state is "
                                                          "taken: TRACKER_UPDATE_S after the estimate's arrival) "
                                                          "or worker (RealtimeTracker's process, sent on arrival, "
                                                          "its state taken at the same time): the same states "
                                                          "and runs; inline spares the simulation the two "
                                                          "processes' wake-ups, which on a loaded machine cost "
                                                          "more than the updates")
    tracker_max_extrapolation_s: Float = Field(2.5, ge=0.0, le=600.0, description="the tracker reference is "
                                               "extrapolated at most this long past its track's last measurement, "
                                               "then held (a backstop: the uncertainty bound below is the rule)")
    tracker_hold_sigma_t: Float = Field(0.08, gt=0.0, le=10.0, description="the followed track's predicted "
                                        "position standard deviation (sqrt of the trace of its covariance's "
                                        "translation block, m) beyond which its extrapolation stops and the "
                                        "reference is held there: the predicted covariance, not a fixed time, "
                                        "says when the motion model is no longer to be trusted")
    tracker_switch_stale_s: Float = Field(600.0, gt=0.0, le=600.0, description="a followed track still valid "
                                          "but unmeasured for longer than this (s, from its last image) is left "
                                          "for a valid confirmed track of the label measured since (the "
                                          "estimates went there); 600: never (chosen on training seeds: 0.6 and "
                                          "1.0 s changed nothing there, results/robot_training.md)")
    reference_blend_s: Float = Field(0.4, ge=0.0, le=10.0, description="tracker: a new estimate's correction of "
                                     "the reference (or a switch of track) is spread over this long (a smooth "
                                     "blend from the old reference to the new one, zero velocity at both ends) "
                                     "instead of a step, the track's extrapolated motion kept; 0: a step. Chosen "
                                     "on training seeds (0.2 or 0.4 s; results/robot_training.md)")
    limiter: JumpLimiterConfig = JumpLimiterConfig()
    video: Bool = Field(True, description="write the side-by-side video")
    panda: PandaConfig = PandaConfig()
    controller: ControllerConfig = ControllerConfig()
    target: TargetConfig = TargetConfig()
    occluder: OccluderConfig = OccluderConfig()
    camera: CameraConfig = CameraConfig()
    estimator: EstimatorConfig = EstimatorConfig()

    @model_validator(mode="after")
    def _consistent(self) -> RobotRunConfig:
        lo, hi = self.target.workspace
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise ValueError("target.workspace: min exceeds max")
        if all(v == 0.0 for v in self.target.view_from):
            raise ValueError("target.view_from: must not be zero")
        if self.estimator.rate_hz > self.camera.fps:
            raise ValueError("estimator.rate_hz: exceeds camera.fps (the estimator runs on camera images)")
        if self.occluder.distance >= self.target.standoff:
            raise ValueError("occluder.distance: must be less than target.standoff (between camera and target)")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError("variants: listed twice")
        return self


def config_names() -> list[str]:
    """The bundled scenarios (pandaloop/configs/*.yaml), by name."""
    return sorted(p.stem for p in CONFIGS_DIR.glob("*.yaml"))


def check_tracker(cfg: RobotRunConfig, source: str = "<config>") -> None:
    """ConfigError naming ``tracker_preset`` or ``tracker_set[i]`` (and the key) unless the tracker's config
    loads: checked before any simulation, not when the tracker variant starts."""
    from posecore.errors import ConfigError
    from tracker.config import load_config

    try:
        load_config(preset=cfg.tracker_preset)
    except ConfigError as exc:
        raise ConfigError(f"{source}: tracker_preset: {exc}") from None
    for i, item in enumerate(cfg.tracker_set):
        try:
            load_config(preset=cfg.tracker_preset, overrides=list(cfg.tracker_set[:i + 1]))
        except ConfigError as exc:
            msg = str(exc).removeprefix("<defaults>: ")
            key = item.split("=", 1)[0].strip()
            msg = msg.removeprefix(f"{key}: ")  # the item's key is named once, in full
            raise ConfigError(f"{source}: tracker_set[{i}]: {key}: {msg}") from None


def load_run_config(name_or_path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> RobotRunConfig:
    """A bundled scenario by name or a YAML file, with ``key.path=value`` overrides; the tracker settings
    checked too (:func:`check_tracker`)."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists() and str(name_or_path) in config_names():
        p = CONFIGS_DIR / f"{name_or_path}.yaml"
    cfg = load_model(RobotRunConfig, p, overrides)
    check_tracker(cfg, str(p))
    return cfg
