"""Constant pose: a pose random walk, ``BetweenFactorPose3(X_{k-1}, X_k, I, Q_pose dt)``.

``Q_pose = diag(pose_noise_r x3, pose_noise_t x3)`` (rad^2/s, m^2/s, ``[omega; v]``, object frame); no derivatives
in the state, so the pose does not move while unseen and its covariance grows by ``Q_pose dt``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import gtsam
import numpy as np

from tracker.motion import MAX_MOTION_STIFFNESS, floor_blocks
from tracker.motion_models.base import MotionModel

if TYPE_CHECKING:
    from tracker.config import MotionConfig


def pose_noise_density(cfg: MotionConfig) -> np.ndarray:
    """(6,) ``[pose_noise_r x3, pose_noise_t x3]`` (rad^2/s, m^2/s)."""
    return np.array([cfg.pose_noise_r] * 3 + [cfg.pose_noise_t] * 3)


def pose_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 pose random-walk covariance diag(pose_noise_r x3, pose_noise_t x3) * dt ([omega; v])."""
    return np.diag([cfg.pose_noise_r] * 3 + [cfg.pose_noise_t] * 3) * dt


def conditioned_pose_noise(cfg: MotionConfig, dt: float, ref_cov: np.ndarray,
                           max_stiffness: float = MAX_MOTION_STIFFNESS) -> tuple[np.ndarray, bool]:
    """The constant-pose factor's covariance: :func:`pose_noise` over ``dt`` (floored at ``min_dt``), each block
    floored at the largest variance of the same block of ``ref_cov`` (6x6, the state it links) divided by
    ``max_stiffness`` (see ``MAX_MOTION_STIFFNESS``). Returns (6x6 covariance, whether the floor bound)."""
    dt = max(dt, cfg.min_dt)
    var, bound = floor_blocks(pose_noise_density(cfg), ref_cov, dt, max_stiffness)
    return np.diag(var * dt), bound


class ConstantPose(MotionModel):
    """The paper's constant-pose model (static objects)."""

    name = "constant_pose"

    def motion_factors(self, keys_prev, keys, dt, ref_cov):
        cov, floored = conditioned_pose_noise(self.cfg, dt, ref_cov)
        noise = gtsam.noiseModel.Diagonal.Variances(np.ascontiguousarray(np.diag(cov), dtype=np.float64))
        return [gtsam.BetweenFactorPose3(keys_prev[0], keys[0], gtsam.Pose3(), noise)], floored

    def growth(self, dt):
        return (), pose_noise_density(self.cfg) * np.asarray(dt, dtype=np.float64)[..., None]
