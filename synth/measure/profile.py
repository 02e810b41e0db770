"""Estimator profiles: the parameters of the simulated per-frame pose estimator, as frozen config models loaded
from YAML with :mod:`posecore.config` (unknown keys, wrong types and out-of-range values name the file and key).

Units: metres, radians, seconds, pixels, degrees where a key ends in ``_deg``. ``sigma(n_px) = a * exp(-b *
n_px)`` (a in m or rad, b per pixel), or a power law (``form: power``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from posecore.config import Float, FloatIn, Int, Str, config_model, load_model, to_dict
from posecore.errors import ConfigError
from posecore.resources import package_path

PROFILES_DIR = package_path("synth", "profiles")


@config_model
class SigmaModel:
    """``sigma(n_px) = scale * a * exp(-b * n_px)`` (``form: exp``, the tracker's model) or ``scale * a * (1 +
    n_px / px_ref) ** -power`` (``form: power``, a heavier tail towards large objects that the tracker's model
    does not describe), floored at ``min``. ``b`` is unused with ``power``, ``px_ref`` / ``power`` with ``exp``."""

    a: Float = Field(1e-2, ge=0.0, description="sigma at zero pixels (m or rad)")
    b: Float = Field(2e-5, ge=0.0, description="decay per visible pixel")
    scale: Float = Field(1.0, ge=0.0, description="multiplier on a (calibration knob)")
    min: Float = Field(0.0, ge=0.0, description="floor on sigma")
    form: Literal["exp", "power"] = "exp"
    px_ref: Float = Field(1000.0, ge=1.0, description="power form: pixel count at which sigma has halved ** power")
    power: Float = Field(0.5, ge=0.0, le=10.0, description="power form: exponent")


@config_model
class DetectionModel:
    """Probability that a GT instance is detected in a frame (multiplicative factors, each in [0, 1]).

    visibility: ``sigmoid((visib_fract - visib_mid) / visib_width)``; size: ``sigmoid((log(px_count_visib) -
    log(px_mid)) / px_width)``; truncation: ``1 - truncation_penalty * f_out`` with ``f_out`` the fraction of
    the projection outside the image (1 - px_count_valid / px_count_all); blur: ``blur_factor`` on frames flagged
    ``blurred``; speed: ``exp(-speed_px / speed_px_scale)`` with ``speed_px`` the image-space blur length
    (pixels moved by the object centre during the exposure, from the object and camera twists).
    ``correlation``: AR(1) coefficient per frame of the latent variable (Gaussian copula) that decides
    detection, so misses come in stretches while the per-frame rate stays the product above.
    """

    p_max: Float = Field(0.8, ge=0.0, le=1.0)
    visib_mid: Float = Field(0.3, ge=0.0, le=1.0)
    visib_width: Float = Field(0.08, ge=1e-6)
    px_mid: Float = Field(500.0, ge=1.0)
    px_width: Float = Field(0.45, ge=1e-6)
    truncation_penalty: Float = Field(0.5, ge=0.0, le=1.0)
    blur_factor: Float = Field(0.6, ge=0.0, le=1.0)
    speed_px_scale: Float = Field(200.0, ge=1e-6)
    correlation: Float = Field(0.8, ge=0.0, le=0.999)


@config_model
class NoiseModel:
    """Pose error of a correct detection. Translation in frame C' (``frame: cprime``: camera origin, z along the
    ray to the object) or in the camera frame (``frame: camera``: xy sigma along camera x and y, z sigma along the
    optical axis, which the tracker's C' model does not describe off-axis), rotation in the object frame (right
    perturbation ``R_co Exp(w)``). ``correlation``: AR(1) coefficient per frame of the standardised error of one
    object track (stationary variance sigma^2; ``temporal.process: frame`` only). ``blur_scale``: sigma multiplier
    on blurred frames; ``occlusion_scale`` / ``truncation_scale``: sigma multiplied by ``1 + occlusion_scale * (1
    - visib_fract)`` and ``1 + truncation_scale * f_out`` (the image raises the error beyond ``sigma(n_px)``).
    ``tail_dof``: 0 for Gaussian errors, else each standardised component is mapped to a Student-t with that many
    degrees of freedom, rescaled to unit variance (same correlation structure, heavy tails). ``a``, ``b`` default
    to the paper's fit on HOPE-Video (results/calibration.md has the bundled profile's scale)."""

    xy: SigmaModel = Field(default_factory=lambda: SigmaModel(2.6e-3, 2.0e-5))
    z: SigmaModel = Field(default_factory=lambda: SigmaModel(2.2e-2, 1.5e-5))
    rot: SigmaModel = Field(default_factory=lambda: SigmaModel(0.14, 3.7e-5))
    correlation: Float = Field(0.9, ge=0.0, le=0.999)
    blur_scale: Float = Field(1.5, ge=0.0)
    occlusion_scale: Float = Field(0.0, ge=0.0, description="sigma x (1 + this * (1 - visib_fract))")
    truncation_scale: Float = Field(0.0, ge=0.0, description="sigma x (1 + this * fraction outside the image)")
    frame: Literal["cprime", "camera"] = "cprime"
    tail_dof: Float = Field(0.0, ge=0.0, description="0 = Gaussian; > 2: Student-t degrees of freedom (unit variance)")

    @model_validator(mode="after")
    def _finite_variance(self) -> NoiseModel:
        if 0.0 < self.tail_dof <= 2.0:
            raise ValueError(f"tail_dof: {self.tail_dof} must be 0 (Gaussian) or above 2 (finite variance)")
        return self


@config_model
class GrossMode:
    """One heavy-tailed error mode, a Markov switching state: ``fraction`` of detections in it (stationary) and
    ``mean_frames`` its mean duration (frames). Rates are scaled up on blurred frames / low visibility by the
    owner's ``blur_boost`` / ``occlusion_boost``."""

    fraction: Float = Field(0.05, ge=0.0, le=0.9)
    mean_frames: Float = Field(10.0, ge=1.0)


@config_model
class GrossModel:
    """Gross errors. ``flip``: near-symmetric pose (180 deg about a box axis; a rotation about the axis of
    cans and bottles, angle uniform in [flip_min_deg, 360 - flip_min_deg]). ``depth``: translation scaled along
    the ray by ``1 + d``, ``d = depth_sigma * n + depth_min * sign(n)``, ``n ~ N(0, 1)`` (drawn once per
    stretch; ``depth_min`` keeps depth errors gross, e.g. above the 100 mm that persistence reports count as
    gross). ``confusion``: the estimate is put on another visible instance of the same label (only where one
    exists). ``occlusion_boost``: entry rates (``process: view``: the gross tail) are multiplied by ``1 +
    occlusion_boost * (1 - visib_fract)``, ``blur_boost`` likewise on blurred frames."""

    flip: GrossMode = Field(default_factory=lambda: GrossMode(0.05, 15.0))
    depth: GrossMode = Field(default_factory=lambda: GrossMode(0.03, 10.0))
    confusion: GrossMode = Field(default_factory=lambda: GrossMode(0.05, 10.0))
    depth_sigma: Float = Field(0.15, ge=0.0, le=1.0)
    depth_min: Float = Field(0.0, ge=0.0, le=0.8, description="smallest relative depth error of a depth error")
    flip_min_deg: Float = Field(60.0, ge=0.0, le=180.0)
    occlusion_boost: Float = Field(1.0, ge=0.0)
    blur_boost: Float = Field(1.0, ge=0.0)


@config_model
class FalsePositiveModel:
    """False positives. ``wrong_label``: per GT instance that is visible, a Markov state (``fraction`` of frames,
    ``mean_frames``) emitting a detection with another label at or near it (offset ``near_sigma`` m in the
    camera frame). ``spurious_rate``: Poisson mean per frame of detections of a random dataset label at a random
    place in the view frustum (depth uniform in ``spurious_depth`` m)."""

    wrong_label: GrossMode = Field(default_factory=lambda: GrossMode(0.025, 8.0))
    near_sigma: Float = Field(0.02, ge=0.0)
    spurious_rate: Float = Field(0.1, ge=0.0)
    spurious_depth: tuple[FloatIn(0.01), FloatIn(0.01)] = Field((0.3, 1.2), description="[min, max], m")


@config_model
class ViewField:
    """A smooth random function of the object's orientation relative to the line of sight (frame C'), one per
    object instance (``synth.measure.viewfield``): its correlation between two views is ``k(sqrt((dtheta /
    view_deg)^2 + (dpsi / roll_deg)^2))`` with ``dtheta`` the change of the viewing direction in the object frame,
    ``dpsi`` the in-plane rotation about the line of sight and ``k`` a Matern kernel of smoothness ``nu`` scaled
    to ``k(1) = 1/e`` (``nu`` 0.5: the exponential ``exp(-r)``, falling linearly from 1 at small view changes;
    1.5 or more: flat at zero), times ``1 - iid``: a fraction ``iid`` of the variance is drawn afresh every frame
    (what a real estimator's image noise does). ``roll_deg`` must exceed ``view_deg / sqrt(2)`` (a tilt of the
    view also turns the in-plane axes)."""

    view_deg: Float = Field(10.0, ge=0.1, description="viewing-direction change for 1/e correlation (deg)")
    roll_deg: Float = Field(30.0, ge=0.1, description="in-plane rotation for 1/e correlation (deg)")
    iid: Float = Field(0.05, ge=0.0, le=1.0, description="fraction of the variance independent per frame")
    nu: Float = Field(1.5, ge=0.25, le=10.0, description="Matern smoothness of the kernel (0.5: exponential)")

    @model_validator(mode="after")
    def _roll_exceeds_tilt(self) -> ViewField:
        if self.roll_deg <= self.view_deg / 2**0.5:
            raise ValueError(f"roll_deg: {self.roll_deg} must exceed view_deg / sqrt(2) = "
                             f"{self.view_deg / 2**0.5:.3g}")
        return self


@config_model
class ViewProcess:
    """Fields of ``temporal.process: view``: one per error axis of the non-gross error (``x``, ``y`` and ``z`` of
    the translation frame, ``rot`` for the three rotation components), ``gross`` for the gross-error state (which
    mode, and its flip / depth parameters) and ``wrong_label`` for wrong-label detections. ``features``: random
    Fourier features per field component (more: closer to the exact correlation, slower)."""

    x: ViewField = Field(default_factory=lambda: ViewField(16.0, 30.0, 0.05))
    y: ViewField = Field(default_factory=lambda: ViewField(7.0, 14.0, 0.05))
    z: ViewField = Field(default_factory=lambda: ViewField(7.0, 14.0, 0.05))
    rot: ViewField = Field(default_factory=lambda: ViewField(12.0, 24.0, 0.05))
    gross: ViewField = Field(default_factory=lambda: ViewField(20.0, 40.0, 0.05))
    wrong_label: ViewField = Field(default_factory=lambda: ViewField(20.0, 40.0, 0.05))
    features: Int = Field(128, ge=4, le=4096, description="random Fourier features per field component")


@config_model
class TemporalModel:
    """How errors persist. ``process: frame`` (the default, what profiles without the key get): the standardised
    pose error is an AR(1) process over frames (``noise.correlation``) and gross-error / wrong-label states are
    Markov chains with mean durations ``mean_frames``. ``process: view``: the non-gross error and the gross and
    wrong-label states are smooth random functions of the object's pose relative to the camera (``view``, see
    :class:`ViewProcess`), so an object seen again from the same view gets about the same error, whatever the
    time between; ``noise.correlation`` and every ``mean_frames`` are then unused (the gross modes' ``fraction``
    still sets how often they occur). Detection stays an AR(1) process over frames in both.

    ``view_deg`` (frame processes only): the change of the object's orientation relative to the line of sight
    (frame C', see ``posecore.geometry.ray_frame``) over which the frame processes decorrelate by ``1/e``: per frame the
    AR(1) coefficients are multiplied by ``d = exp(-dtheta / view_deg)`` (``dtheta`` the view change since the
    previous frame), and the probability that a gross-error / wrong-label stretch goes on is ``(1 - 1 /
    mean_frames) * d`` (entry rates follow, so the stationary fractions stay). ``0`` turns this off. With
    ``process: view`` it applies to detection alone."""

    process: Literal["frame", "view"] = "frame"
    view_deg: Float = Field(0.0, ge=0.0, le=180.0, description="deg of view change for 1/e decorrelation; 0 = off")
    view: ViewProcess = Field(default_factory=ViewProcess)


@config_model
class SizeModel:
    """How the rates of gross errors and wrong-label detections depend on the estimate's visible pixel count ``n``
    (``enabled: false``, the default: they do not). Each rate is multiplied by ``m(n) = floor + (1 - floor) *
    sigmoid(-(ln n - ln n_mid) / width)``, so the profile's fractions are the rates of the smallest objects and
    ``floor`` times them the rate of the largest. ``n_mid = px_mid``, in pixels with ``relative: false``; with
    ``relative: true``, ``px_mid`` is a share of the dataset's pixel scale: the median visible pixel count of its
    GT instances with visib_fract >= 0.05 (all scenes, so that a scene's estimates do not depend on which scenes
    are measured), or ``reference_px`` where there is no dataset (the closed loop)."""

    enabled: bool = False
    px_mid: Float = Field(0.3, gt=0.0, description="n at which m is halfway (px, or a share of the pixel scale)")
    relative: bool = True
    width: Float = Field(0.3, ge=1e-3, description="ln-pixel width of the logistic step")
    floor: Float = Field(0.05, ge=0.0, le=1.0, description="m of the largest objects")
    reference_px: Float = Field(7500.0, gt=0.0, description="pixel scale without a dataset (relative: true)")


@config_model
class ScoreModel:
    """Score per detection: ``sigmoid(bias + visib_gain * (visib_fract - 0.5) - error_gain * e - gross_penalty *
    [gross] - fp_penalty * [false positive] + N(0, noise))`` with ``e`` the standardised pose-error norm."""

    bias: Float = 2.0
    visib_gain: Float = 2.0
    error_gain: Float = 0.3
    gross_penalty: Float = 1.0
    fp_penalty: Float = 1.5
    noise: Float = Field(1.0, ge=0.0)


@config_model
class TimingModel:
    """Simulated run time per image (s): ``base_s + per_detection_s * n`` (the CSV's ``time`` column)."""

    base_s: Float = Field(0.05, ge=0.0)
    per_detection_s: Float = Field(0.004, ge=0.0)


@config_model
class Profile:
    """A whole estimator profile. ``method``: the results file's method name (no ``_``)."""

    method: Str = "cosypose"
    description: Str = ""
    detection: DetectionModel = Field(default_factory=DetectionModel)
    noise: NoiseModel = Field(default_factory=NoiseModel)
    gross: GrossModel = Field(default_factory=GrossModel)
    false_positives: FalsePositiveModel = Field(default_factory=FalsePositiveModel)
    temporal: TemporalModel = Field(default_factory=TemporalModel)
    size: SizeModel = Field(default_factory=SizeModel)
    score: ScoreModel = Field(default_factory=ScoreModel)
    timing: TimingModel = Field(default_factory=TimingModel)

    @model_validator(mode="after")
    def _file_name(self) -> Profile:
        if not self.method or "_" in self.method or "-" in self.method:
            raise ValueError(f"method: {self.method!r} must be non-empty without '_' or '-' (BOP file names)")
        return self

    def to_dict(self) -> dict:
        return to_dict(self)


def profile_names() -> list[str]:
    """Names of the bundled profiles (``synth/profiles/*.yaml``)."""
    return sorted(p.stem for p in PROFILES_DIR.glob("*.yaml"))


def load_profile(name_or_path: str | Path = "cosypose", overrides: list[str] | None = None) -> Profile:
    """A bundled profile by name (``cosypose``) or a YAML file, with ``key.path=value`` overrides applied;
    errors name the file and the key."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        if str(name_or_path) not in profile_names():
            raise ConfigError(f"unknown profile {str(name_or_path)!r} (bundled: {', '.join(profile_names())}; "
                              "or give a YAML path)")
        p = PROFILES_DIR / f"{name_or_path}.yaml"
    return load_model(Profile, p, overrides or ())
