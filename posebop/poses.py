"""Conversion between 4x4 poses in metres and BOP's row-major rotation lists with millimetre translations."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def pose_from_bop(R: Sequence[float], t: Sequence[float]) -> np.ndarray:
    """``T_ab`` (4x4, metres) from a BOP row-major rotation (9 values) and translation (3 values, mm)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64).reshape(3, 3)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3) / 1000.0
    return T


def pose_to_bop(T: np.ndarray) -> tuple[list[float], list[float]]:
    """BOP ``(R row-major 9 values, t in mm 3 values)`` of a 4x4 pose in metres."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, :3].reshape(9).tolist(), (T[:3, 3] * 1000.0).tolist()


def rotation_error(R: np.ndarray, tol: float = 1e-3) -> float:
    """How far ``R`` is from a rotation: max of |R^T R - I| entries and |det R - 1|."""
    R = np.asarray(R, dtype=np.float64)
    return float(max(np.abs(R.T @ R - np.eye(3)).max(), abs(np.linalg.det(R) - 1.0)))


def is_rotation(R: np.ndarray, tol: float = 1e-3) -> bool:
    """True when ``R`` is finite and orthonormal with determinant +1 within ``tol``."""
    R = np.asarray(R, dtype=np.float64)
    return bool(R.shape == (3, 3) and np.all(np.isfinite(R)) and rotation_error(R) < tol)


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform, exact in rotation."""
    Ti = np.eye(4)
    R = T[:3, :3]
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def ray_frame(t_co: np.ndarray) -> np.ndarray:
    """``R_cc'`` (3x3): the paper's frame C' at the camera origin with its z axis towards the object centre
    ``t_co`` (m, camera frame). Its x axis is the camera x axis orthogonalised against the ray (camera y when
    the ray is along camera x); on the optical axis C' is the camera frame. Shared by the estimator simulator
    and the covariance fit so that both express errors in the same axes."""
    n = float(np.linalg.norm(t_co))
    z = np.array([0.0, 0.0, 1.0]) if n < 1e-9 else np.asarray(t_co, float) / n
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])

