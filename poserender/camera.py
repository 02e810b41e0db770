"""An exact pinhole camera in MuJoCo, and the frame change between MuJoCo and OpenCV cameras.

MuJoCo cameras look along -z with y up; OpenCV cameras (the project's convention) look along +z with y down:
``R_cv_mj = diag(1, -1, -1)``.
"""

from __future__ import annotations

import numpy as np

R_CV_MJ = np.diag([1.0, -1.0, -1.0])


def configure_camera(cam, K: np.ndarray, width: int, height: int) -> None:
    """Give an ``mjsCamera`` (MjSpec) the exact intrinsics ``K`` at ``width`` x ``height`` pixels.

    MuJoCo 4's principal point is an offset from the image centre measured in a mirrored sense, with pixel
    centres at half-integers: ``principal = (W/2 - 0.5 - cx, H/2 - 0.5 - cy)`` reproduces BOP/OpenCV's
    ``u = fx X/Z + cx`` (tests/poserender recover K from rendered depth to 0.01 px).
    """
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    cam.resolution = [int(width), int(height)]
    cam.sensor_size = [float(width) / 1000.0, float(height) / 1000.0]
    cam.focal_pixel = [fx, fy]
    cam.principal_pixel = [width / 2.0 - 0.5 - cx, height / 2.0 - 0.5 - cy]


def mj_camera_pose(T_wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo camera ``(pos, xmat 3x3)`` in world for an OpenCV camera pose ``T_wc``."""
    return T_wc[:3, 3].copy(), T_wc[:3, :3] @ R_CV_MJ


def rotation_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of a rotation matrix (w >= 0)."""
    from poserender.backend import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q if q[0] >= 0 else -q
