"""Constant velocity: the body twist ``V_k`` (rad/s, m/s, ``[omega; v]``, object frame) joins the state.

Factor: ``WnoaMotionFactorPose3(X_{k-1}, V_{k-1}, X_k, V_k)`` with ``dt = t_k - t_{k-1}``: GTSAM's
white-noise-on-acceleration prior on SE(3) (Barfoot's constant-velocity Gaussian process), error
``[Log(X_{k-1}^-1 X_k) - V_{k-1} dt;  J_r^-1(.) V_k - V_{k-1}]`` (pose by integration of the twist, and the
paper's velocity-difference residual) with the exact discretised covariance ``[Q dt^3/3, Q dt^2/2; Q dt^2/2,
Q dt]``, ``Q = diag(accel_noise_r x3, accel_noise_t x3)`` the velocity random-walk intensity. Never a stiff
constraint: the pose block is the integrated velocity noise. Extrapolation ``T Exp(V dt)`` (a screw motion),
covariance growth ``Q_v dt^2 + Q dt^3 / 3`` (the paper's form).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gtsam
import numpy as np

from tracker.motion import MAX_MOTION_STIFFNESS, BlockFloor, floor_blocks
from tracker.motion_models.base import MotionModel

if TYPE_CHECKING:
    from tracker.config import MotionConfig


def wnoa_psd(cfg: MotionConfig) -> np.ndarray:
    """(6,) velocity random-walk intensity ``[accel_noise_r x3, accel_noise_t x3]`` (rad^2/s^3, m^2/s^3; the
    power spectral density of the white acceleration, ``[omega; v]``), floored at 1e-12 so that zero cannot
    make a singular noise model."""
    return np.maximum(np.array([cfg.accel_noise_r] * 3 + [cfg.accel_noise_t] * 3, dtype=np.float64), 1e-12)


def conditioned_wnoa_psd(cfg: MotionConfig, dt: float, ref_cov: np.ndarray,
                         max_stiffness: float = MAX_MOTION_STIFFNESS) -> tuple[np.ndarray, bool]:
    """(6,) intensity for the constant-velocity factor over ``dt`` (floored at ``min_dt``): :func:`wnoa_psd`,
    raised per block where needed so that the factor's stiffest direction (variance ``Q dt^3 / 12``, the pose
    given the twist) stays within ``max_stiffness`` of the largest pose variance in ``ref_cov`` (6x6). Raising
    the intensity loosens the twist link as well, never the kinematics (the pose still follows ``V dt``).
    Returns (psd, whether the floor bound)."""
    dt = max(dt, cfg.min_dt)
    return floor_blocks(wnoa_psd(cfg), ref_cov, dt**3 / 12.0, max_stiffness)


def velocity_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 velocity random-walk covariance over dt: diag(accel_noise_r x3, accel_noise_t x3) * dt ([omega; v])
    (the velocity block of the constant-velocity motion factor)."""
    return np.diag(wnoa_psd(cfg)) * max(dt, cfg.min_dt)


def integration_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 pose block of the constant-velocity motion factor: the velocity random walk integrated over dt,
    ``Q dt^3 / 3`` ([omega; v]). Never near zero thanks to ``min_dt``."""
    dt = max(dt, cfg.min_dt)
    return np.diag(wnoa_psd(cfg)) * dt**3 / 3.0


class ConstantVelocity(MotionModel):
    """The paper's constant-velocity model (moving objects)."""

    name = "constant_velocity"
    derivatives = ("twist",)
    symbols = "v"

    def init_sigmas(self):
        m = self.cfg
        return (np.array([m.init_velocity_sigma_r] * 3 + [m.init_velocity_sigma_t] * 3),)

    def __init__(self, cfg: MotionConfig):
        super().__init__(cfg)
        self._psd = wnoa_psd(cfg)  # per config (frozen): the update path needs it for every factor
        self._psd.setflags(write=False)
        self._floor = BlockFloor(self._psd, MAX_MOTION_STIFFNESS)
        self._min_dt = cfg.min_dt

    def motion_factors(self, keys_prev, keys, dt, ref_cov):
        # = conditioned_wnoa_psd(self.cfg, dt, ref_cov), with the intensity and its block minima computed once
        psd, floored = self._floor(ref_cov, max(dt, self._min_dt) ** 3 / 12.0)
        factor = gtsam.WnoaMotionFactorPose3(gtsam.StateData(keys_prev[0], keys_prev[1], 0.0),
                                             gtsam.StateData(keys[0], keys[1], dt), psd)
        return [factor], floored

    def increment(self, derivs, dt):
        return derivs[0] * dt

    def growth(self, dt):
        dt = np.asarray(dt, dtype=np.float64)
        return (dt * dt,), self._psd * (dt**3 / 3.0)[..., None]
