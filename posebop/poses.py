"""BOP pose I/O: 4x4 poses in metres to and from BOP's row-major rotation lists with millimetre translations.

The maths of poses (inverse, rotation checks, frames) lives in ``posecore.geometry``."""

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
