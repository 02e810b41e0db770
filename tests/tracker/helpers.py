"""Synthetic measurement streams for the tracker tests (noise drawn from the paper's covariance model)."""

from __future__ import annotations

import numpy as np

from posecore.geometry import se3_exp
from tracker.config import CovarianceConfig
from tracker.covariance import measurement_cov
from tracker.types import Detection

RADIUS = {1: 0.05, 2: 0.05}


def pose(t=(0.0, 0.0, 0.6), rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    return se3_exp(np.r_[np.asarray(rotvec, float), 0.0, 0.0, 0.0]) @ _trans(t)


def _trans(t) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = t
    return T


def noisy(T_co: np.ndarray, n_px: float, rng: np.random.Generator, cfg: CovarianceConfig | None = None) -> np.ndarray:
    """``T_co Exp(xi)`` with xi drawn from the paper's measurement covariance at ``n_px``."""
    cov = measurement_cov(T_co, n_px, cfg or CovarianceConfig())
    xi = rng.multivariate_normal(np.zeros(6), cov)
    return T_co @ se3_exp(xi)


def det(obj_id: int, T_co: np.ndarray, n_px: float = 40000.0, score: float = 1.0) -> Detection:
    return Detection(obj_id, T_co, n_px, score)
