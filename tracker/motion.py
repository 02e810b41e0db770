"""Motion models as pure functions: SE(3) exponential, extrapolation, process noise and its growth.

Tangent order ``[omega; v]`` (GTSAM); twists are body-frame: ``T(t + dt) = T(t) @ exp_se3(twist * dt)``.
"""

from __future__ import annotations

import math

import numpy as np

from tracker.config import MotionConfig
from tracker.covariance import skew


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (rad), Rodrigues' formula."""
    th = math.sqrt(float(w @ w))
    K = skew(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / th**2) * K @ K


def exp_se3(xi: np.ndarray) -> np.ndarray:
    """4x4 ``Exp(xi)`` for ``xi = [omega; v]`` (rad, m), equal to ``gtsam.Pose3.Expmap(xi).matrix()``."""
    w, v = xi[:3], xi[3:]
    th = math.sqrt(float(w @ w))
    K = skew(w)
    K2 = K @ K
    if th < 1e-8:
        R = np.eye(3) + K + 0.5 * K2
        V = np.eye(3) + 0.5 * K + K2 / 6.0
    else:
        s, c = math.sin(th), math.cos(th)
        R = np.eye(3) + (s / th) * K + ((1.0 - c) / th**2) * K2
        V = np.eye(3) + ((1.0 - c) / th**2) * K + ((th - s) / th**3) * K2
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = V @ v
    return T


def pose_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 pose random-walk covariance diag(pose_noise_r x3, pose_noise_t x3) * dt ([omega; v])."""
    return np.diag([cfg.pose_noise_r] * 3 + [cfg.pose_noise_t] * 3) * dt


def velocity_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 velocity random-walk covariance diag(accel_noise_r x3, accel_noise_t x3) * dt ([omega; v])."""
    return np.diag([cfg.accel_noise_r] * 3 + [cfg.accel_noise_t] * 3) * dt


def integration_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """Covariance of the pose-integration factor of the constant-velocity model: the velocity random walk
    integrated over dt (q dt^3 / 3) plus the pose random walk. Never near zero thanks to ``min_dt``."""
    dt = max(dt, cfg.min_dt)
    return np.diag([cfg.accel_noise_r] * 3 + [cfg.accel_noise_t] * 3) * dt**3 / 3.0 + pose_noise(cfg, dt)


def extrapolate_pose(T: np.ndarray, twist: np.ndarray | None, dt: float) -> np.ndarray:
    """Pose after ``dt`` seconds: unchanged without a twist (constant pose), ``T Exp(twist dt)`` otherwise."""
    if twist is None or dt <= 0.0:
        return T
    return T @ exp_se3(twist * dt)


def extrapolate_cov(cfg: MotionConfig, cov_pose: np.ndarray, cov_twist: np.ndarray | None, dt: float) -> np.ndarray:
    """Covariance growth while unseen. Constant pose: ``Q + Q_drift dt``; constant velocity:
    ``Q + Q_v dt^2 + Q_drift dt^3 / 3 + Q_pose dt`` (the paper's form; pose-velocity correlation neglected)."""
    if dt <= 0.0:
        return cov_pose
    if cov_twist is None:
        return cov_pose + pose_noise(cfg, dt)
    return (cov_pose + cov_twist * dt * dt + np.diag([cfg.accel_noise_r] * 3 + [cfg.accel_noise_t] * 3) * dt**3 / 3.0
            + pose_noise(cfg, dt))
