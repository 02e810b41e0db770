"""Constant acceleration: the body twist ``V_k`` and its rate ``A_k`` (rad/s^2, m/s^2, ``[omega; v]``, object
frame) join the state; white noise on jerk (the paper's formulation allows higher derivatives).

Factor (Tang, Yoon and Barfoot's white-noise-on-jerk prior on SE(3), in local variables at ``X_{k-1}``; one
Python ``CustomFactor`` on the six variables), ``xi = Log(X_{k-1}^-1 X_k)``::

    e = [xi - V_{k-1} dt - A_{k-1} dt^2/2;  J_r^-1(xi) V_k - V_{k-1} - A_{k-1} dt;  A_k - A_{k-1}]

with the exact discretised covariance ``Q (x) [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6,
dt^2/2, dt]]``, ``Q = diag(jerk_noise_r x3, jerk_noise_t x3)`` (rad^2/s^5, m^2/s^5) the twist-rate random-walk
intensity. The rate row drops the local-variable terms of second order in the step's rotation (``xi`` is a few
hundredths of a radian per frame). Like constant velocity, never a stiff constraint; the floor scale is the
factor's stiffest direction, the pose given twist and rate (variance ``Q dt^5 / 720``).

Extrapolation (the closed form of the prior's mean): ``T Exp(V dt + A dt^2 / 2)``, twist ``V + A dt``;
covariance growth ``Q_V dt^2 + Q_A dt^4 / 4 + Q dt^5 / 20`` (correlations neglected, as for constant velocity).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gtsam
import numpy as np

from tracker.motion import MAX_MOTION_STIFFNESS, floor_blocks
from tracker.motion_models.base import MotionModel

if TYPE_CHECKING:
    from tracker.config import MotionConfig

_I6 = np.eye(6)
_Z6 = np.zeros((6, 6))
_H = 1e-6  # step of the central difference for d(J_r^-1(xi) V)/d(xi)


def wnoj_psd(cfg: MotionConfig) -> np.ndarray:
    """(6,) twist-rate random-walk intensity ``[jerk_noise_r x3, jerk_noise_t x3]`` (rad^2/s^5, m^2/s^5),
    floored at 1e-12 so that zero cannot make a singular noise model."""
    return np.maximum(np.array([cfg.jerk_noise_r] * 3 + [cfg.jerk_noise_t] * 3, dtype=np.float64), 1e-12)


def wnoj_covariance(psd: np.ndarray, dt: float) -> np.ndarray:
    """18x18 covariance of the factor's error ``[pose; twist; rate]`` over ``dt`` for intensity ``psd`` (6,)."""
    c = np.array([[dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
                  [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
                  [dt**3 / 6.0, dt**2 / 2.0, dt]])
    return np.kron(c, np.diag(psd))


def _d_jinv_v(xi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """6x6 derivative of ``J_r^-1(xi) v`` with respect to ``xi`` (central differences of GTSAM's
    ``LogmapDerivative``; exact to ~1e-10, where the usual closed form keeps first order only)."""
    D = np.empty((6, 6))
    for i in range(6):
        step = np.zeros(6)
        step[i] = _H
        D[:, i] = (gtsam.Pose3.LogmapDerivative(xi + step) @ v - gtsam.Pose3.LogmapDerivative(xi - step) @ v) / (2 * _H)
    return D


def wnoj_error(keys: tuple[int, ...], dt: float):
    """The factor's error function for ``gtsam.CustomFactor`` on keys ``(X1, V1, A1, X2, V2, A2)``."""
    k_x1, k_v1, k_a1, k_x2, k_v2, k_a2 = keys
    h2 = 0.5 * dt * dt

    def error(_factor, values: gtsam.Values, H) -> np.ndarray:
        x1, x2 = values.atPose3(k_x1), values.atPose3(k_x2)
        v1, a1 = values.atVector(k_v1), values.atVector(k_a1)
        v2, a2 = values.atVector(k_v2), values.atVector(k_a2)
        H1, H2, J = (np.zeros((6, 6), order="F") for _ in range(3))
        xi = gtsam.Pose3.Logmap(x1.between(x2, H1, H2), J)  # J = J_r^-1(xi)
        e = np.concatenate([xi - v1 * dt - a1 * h2, J @ v2 - v1 - a1 * dt, a2 - a1])
        if H is not None:
            D = _d_jinv_v(xi, v2)
            dx1, dx2 = J @ H1, J @ H2
            H[0] = np.vstack([dx1, D @ dx1, _Z6])
            H[1] = np.vstack([-dt * _I6, -_I6, _Z6])
            H[2] = np.vstack([-h2 * _I6, -dt * _I6, -_I6])
            H[3] = np.vstack([dx2, D @ dx2, _Z6])
            H[4] = np.vstack([_Z6, J, _Z6])
            H[5] = np.vstack([_Z6, _Z6, _I6])
        return e

    return error


class ConstantAcceleration(MotionModel):
    """Constant twist rate (accelerating objects); see the module docstring."""

    name = "constant_acceleration"
    derivatives = ("twist", "twist_rate")
    symbols = "va"

    def init_sigmas(self):
        m = self.cfg
        return (np.array([m.init_velocity_sigma_r] * 3 + [m.init_velocity_sigma_t] * 3),
                np.array([m.init_twist_rate_sigma_r] * 3 + [m.init_twist_rate_sigma_t] * 3))

    def motion_factors(self, keys_prev, keys, dt, ref_cov):
        psd, floored = floor_blocks(wnoj_psd(self.cfg), ref_cov, dt**5 / 720.0, MAX_MOTION_STIFFNESS)
        noise = gtsam.noiseModel.Gaussian.Covariance(wnoj_covariance(psd, dt))
        both = tuple(keys_prev) + tuple(keys)
        return [gtsam.CustomFactor(noise, list(both), wnoj_error(both, dt))], floored

    def increment(self, derivs, dt):
        return derivs[0] * dt + derivs[1] * (0.5 * dt * dt)

    def propagate(self, derivs, dt):
        return derivs[0] + derivs[1] * dt, np.array(derivs[1])

    def growth(self, dt):
        dt = np.asarray(dt, dtype=np.float64)
        return (dt * dt, dt**4 / 4.0), wnoj_psd(self.cfg) * (dt**5 / 20.0)[..., None]
