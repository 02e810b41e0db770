"""Motion models as pure functions: extrapolation, process noise and its growth.

Tangent order ``[omega; v]`` (GTSAM); twists are body-frame: ``T(t + dt) = T(t) @ se3_exp(twist * dt)``
(``posebop.geometry``).
"""

from __future__ import annotations

import gtsam
import numpy as np

from posebop.geometry import se3_exp_batch
from tracker.config import MotionConfig


def pose_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 pose random-walk covariance diag(pose_noise_r x3, pose_noise_t x3) * dt ([omega; v])."""
    return np.diag([cfg.pose_noise_r] * 3 + [cfg.pose_noise_t] * 3) * dt


# The stiff-constraint trap of design.md section 7, measured: GTSAM's Cholesky (iSAM2 and batch) declares the
# system indeterminant once a motion factor's information exceeds that of the state it links by about 5e7 (a
# two-state chain passes at a ratio of 3e7 and fails at 1e8). Process noise that scales with dt goes to ~0 for
# tiny dt (constant pose 1e-8 m^2/s x 1 ms = 1e-11 next to measurement variances of 1e-4 and more), and a far
# object has a large camera-induced variance, so a valid 1 kHz or far-away stream crossed that line. The motion
# covariance is therefore floored at the linked state's largest variance / MAX_MOTION_STIFFNESS, per block
# (rotation, translation): 5x inside the failure line, and never binding at 30 Hz with the shipped presets
# (ratio <= 6e6 there, so 30 Hz results are unchanged). The floor loosens the motion model only while the state
# is less certain than that; it relaxes by itself as the track's marginal tightens.
MAX_MOTION_STIFFNESS = 1.0e7


def block_max_variances(cov: np.ndarray) -> tuple[float, float]:
    """Largest variance (eigenvalue) of the rotation and translation 3x3 blocks of a 6x6 ``[omega; v]``
    covariance: (rad^2, m^2)."""
    cov = np.asarray(cov, dtype=np.float64)
    return float(np.linalg.eigvalsh(cov[:3, :3])[-1]), float(np.linalg.eigvalsh(cov[3:, 3:])[-1])


def _floor_blocks(var: np.ndarray, ref_cov: np.ndarray, scale: float, max_stiffness: float) -> tuple[np.ndarray, bool]:
    """(6,) variances ``[r x3, t x3]`` with ``var * scale`` floored per block at λmax(ref block) / max_stiffness;
    returns the floored (6,) ``var`` and whether the floor bound. The trace bounds λmax from above: the
    eigenvalues are computed only when the floor might bind (a few microseconds otherwise)."""
    ref = np.asarray(ref_cov, dtype=np.float64)
    diag = ref.diagonal().tolist()
    out = var
    bound = False
    for i in (0, 3):
        have = min(var[i:i + 3].tolist()) * scale
        if (diag[i] + diag[i + 1] + diag[i + 2]) <= have * max_stiffness:  # lambda_max <= trace: cannot bind
            continue
        need = float(np.linalg.eigvalsh(ref[i:i + 3, i:i + 3])[-1]) / max_stiffness
        if have < need:
            if not bound:
                out = np.array(var, dtype=np.float64)
            out[i:i + 3] = np.maximum(out[i:i + 3], need / scale)
            bound = True
    return out, bound


def conditioned_pose_noise(cfg: MotionConfig, dt: float, ref_cov: np.ndarray,
                           max_stiffness: float = MAX_MOTION_STIFFNESS) -> tuple[np.ndarray, bool]:
    """The constant-pose factor's covariance: :func:`pose_noise` over ``dt`` (floored at ``min_dt``), each block
    floored at the largest variance of the same block of ``ref_cov`` (6x6, the state it links) divided by
    ``max_stiffness`` (see ``MAX_MOTION_STIFFNESS``). Returns (6x6 covariance, whether the floor bound)."""
    dt = max(dt, cfg.min_dt)
    var, bound = _floor_blocks(np.array([cfg.pose_noise_r] * 3 + [cfg.pose_noise_t] * 3), ref_cov, dt,
                               max_stiffness)
    return np.diag(var * dt), bound


def conditioned_wnoa_psd(cfg: MotionConfig, dt: float, ref_cov: np.ndarray,
                         max_stiffness: float = MAX_MOTION_STIFFNESS) -> tuple[np.ndarray, bool]:
    """(6,) intensity for the constant-velocity factor over ``dt`` (floored at ``min_dt``): :func:`wnoa_psd`,
    raised per block where needed so that the factor's stiffest direction (variance ``Q dt^3 / 12``, the pose
    given the twist) stays within ``max_stiffness`` of the largest pose variance in ``ref_cov`` (6x6). Raising
    the intensity loosens the twist link as well, never the kinematics (the pose still follows ``V dt``).
    Returns (psd, whether the floor bound)."""
    dt = max(dt, cfg.min_dt)
    return _floor_blocks(wnoa_psd(cfg), ref_cov, dt**3 / 12.0, max_stiffness)


def wnoa_psd(cfg: MotionConfig) -> np.ndarray:
    """(6,) velocity random-walk intensity ``[accel_noise_r x3, accel_noise_t x3]`` (rad^2/s^3, m^2/s^3; the
    power spectral density of the white acceleration, ``[omega; v]``), floored at 1e-12 so that zero cannot
    make a singular noise model."""
    return np.maximum(np.array([cfg.accel_noise_r] * 3 + [cfg.accel_noise_t] * 3, dtype=np.float64), 1e-12)


def velocity_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 velocity random-walk covariance over dt: diag(accel_noise_r x3, accel_noise_t x3) * dt ([omega; v])
    (the velocity block of the constant-velocity motion factor)."""
    return np.diag(wnoa_psd(cfg)) * max(dt, cfg.min_dt)


def integration_noise(cfg: MotionConfig, dt: float) -> np.ndarray:
    """6x6 pose block of the constant-velocity motion factor: the velocity random walk integrated over dt,
    ``Q dt^3 / 3`` ([omega; v]). Never near zero thanks to ``min_dt``."""
    dt = max(dt, cfg.min_dt)
    return np.diag(wnoa_psd(cfg)) * dt**3 / 3.0


def extrapolate_pose(T: np.ndarray, twist: np.ndarray | None, dt: float) -> np.ndarray:
    """Pose after ``dt`` seconds: unchanged without a twist (constant pose), ``T Exp(twist dt)`` otherwise."""
    if twist is None or dt <= 0.0:
        return T
    return T @ gtsam.Pose3.Expmap(np.asarray(twist, dtype=np.float64) * dt).matrix()  # = se3_exp, in C++


def extrapolate_cov(cfg: MotionConfig, cov_pose: np.ndarray, cov_twist: np.ndarray | None, dt: float) -> np.ndarray:
    """Covariance growth while unseen (6x6, ``[omega; v]``, object frame). Constant pose: ``Q + Q_drift dt``;
    constant velocity: ``Q + Q_v dt^2 + Q_drift dt^3 / 3`` with ``Q_v`` the twist covariance and ``Q_drift`` the
    velocity random-walk intensity (the paper's form and the motion factor's pose block; pose-velocity
    correlation neglected)."""
    if dt <= 0.0:
        return cov_pose
    if cov_twist is None:
        return cov_pose + pose_noise(cfg, dt)
    return cov_pose + cov_twist * (dt * dt) + np.diag(wnoa_psd(cfg)) * (dt**3 / 3.0)


def extrapolate_poses(T: np.ndarray, twist: np.ndarray, has_twist: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """:func:`extrapolate_pose` for (n, 4, 4) poses, (n, 6) twists, (n,) flags (False: constant pose) and (n,)
    non-negative dt at once. Rows without a twist or with ``dt <= 0`` are returned unchanged (the same array
    when none moves)."""
    move = has_twist & (dt > 0.0)
    if not move.any():
        return T
    out = np.array(T, dtype=np.float64)
    out[move] = T[move] @ se3_exp_batch(twist[move] * dt[move, None])
    return out


def extrapolate_covs(cfg: MotionConfig, cov_pose: np.ndarray, cov_twist: np.ndarray, has_twist: np.ndarray,
                     dt: np.ndarray) -> np.ndarray:
    """:func:`extrapolate_cov` for (n, 6, 6) pose and twist covariances, (n,) flags (False: constant pose, the
    twist covariance is ignored) and (n,) dt at once."""
    dt = np.maximum(np.asarray(dt, dtype=np.float64), 0.0)
    if not (dt > 0.0).any():
        return cov_pose
    n_pose = np.array([cfg.pose_noise_r] * 3 + [cfg.pose_noise_t] * 3)
    psd = wnoa_psd(cfg)
    grow = np.where(has_twist[:, None], psd * (dt**3 / 3.0)[:, None], n_pose * dt[:, None])  # (n, 6) diagonals
    out = np.array(cov_pose, dtype=np.float64)
    tw = has_twist & (dt > 0.0)
    if tw.any():
        out[tw] += cov_twist[tw] * (dt[tw] ** 2)[:, None, None]
    idx = np.arange(6)
    out[:, idx, idx] += grow
    return out
