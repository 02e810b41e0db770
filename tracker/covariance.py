"""The paper's measurement covariance model, as pure functions.

All 6x6 covariances are in GTSAM Pose3 tangent order ``[omega; v]`` (rad, m) for the right perturbation
``T * Exp(xi)`` of the pose they belong to, i.e. expressed in that pose's body frame.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from posecore.config import load_yaml, validate
from posecore.geometry import adjoint, invert
from tracker.config import ConfigError, CovarianceConfig


def sigma_of_pixels(a: float, b: float, n_px: float) -> float:
    """sigma(n_px) = a * exp(-b * n_px); negative or non-finite pixel counts count as 0 (largest sigma)."""
    if not math.isfinite(n_px) or n_px < 0:
        n_px = 0.0
    return a * math.exp(-b * n_px)


def ray_direction(t_co: np.ndarray) -> np.ndarray:
    """Unit z axis of frame C' (camera origin, z towards the object centre ``t_co``, metres), in the camera
    frame. An object at the camera origin (undefined ray) uses the optical axis."""
    n = float(np.linalg.norm(t_co))
    if not math.isfinite(n) or n < 1e-9:
        return np.array([0.0, 0.0, 1.0])
    return np.asarray(t_co, dtype=np.float64) / n


def ray_directions(t_co: np.ndarray) -> np.ndarray:
    """:func:`ray_direction` of n centres (n, 3) at once, equal to it row for row (numpy's 3-vector norm is the
    same along an axis as alone)."""
    t_co = np.asarray(t_co, dtype=np.float64).reshape(-1, 3)
    norm = np.linalg.norm(t_co, axis=1)
    bad = ~np.isfinite(norm) | (norm < 1e-9)
    if bad.any():
        t_co = np.where(bad[:, None], np.array([0.0, 0.0, 1.0]), t_co)
        norm = np.where(bad, 1.0, norm)
    return t_co / norm[:, None]


def translation_cov_camera(t_co: np.ndarray, sigma_xy: float, sigma_z: float) -> np.ndarray:
    """R_cc' diag(s_xy^2, s_xy^2, s_z^2) R_cc'^T in the camera frame (m^2).

    Because the C' model is isotropic across the ray, this equals s_xy^2 I + (s_z^2 - s_xy^2) z z^T with z the
    ray direction: no choice of C' x/y axes is needed, so the object on the optical axis is not a special case.
    """
    z = ray_direction(t_co)
    return sigma_xy**2 * np.eye(3) + (sigma_z**2 - sigma_xy**2) * np.outer(z, z)


def measurement_cov(T_co: np.ndarray, n_px: float, cfg: CovarianceConfig) -> np.ndarray:
    """6x6 covariance ``[omega; v]`` of a measured ``T_co`` in the object frame (right perturbation).

    Translation: the C' model rotated into the object frame, ``R_oc Sigma_c R_oc^T``; rotation: isotropic
    ``sigma_r^2 I``; no correlation between them (the paper's model). ``cfg``'s ablation switches replace the
    ray by the optical axis, the decoupled sigmas by one, or the pixel count by a constant.
    """
    if not cfg.pixel_dependent:
        n_px = cfg.constant_n_px
    s_xy = max(sigma_of_pixels(cfg.xy_a, cfg.xy_b, n_px), cfg.min_sigma_t)
    s_z = max(sigma_of_pixels(cfg.z_a, cfg.z_b, n_px), cfg.min_sigma_t)
    s_r = max(sigma_of_pixels(cfg.rot_a, cfg.rot_b, n_px), cfg.min_sigma_r)
    if cfg.translation == "isotropic":
        s_xy = s_z = math.sqrt((2.0 * s_xy**2 + s_z**2) / 3.0)
    T_co = np.asarray(T_co, dtype=np.float64)
    axis = np.array([0.0, 0.0, 1.0]) if cfg.frame == "camera" else ray_direction(T_co[:3, 3])
    u = T_co[:3, :3].T @ axis  # the C' (or optical) axis in the object frame
    cov = np.zeros((6, 6))
    cov[0, 0] = cov[1, 1] = cov[2, 2] = s_r**2
    # R_oc (s_xy^2 I + (s_z^2 - s_xy^2) z z^T) R_oc^T, see translation_cov_camera
    cov[3:, 3:] = (s_z**2 - s_xy**2) * np.outer(u, u)
    cov[3, 3] += s_xy**2
    cov[4, 4] += s_xy**2
    cov[5, 5] += s_xy**2
    return cov


def measurement_covs(T_co: np.ndarray, n_px: np.ndarray, cfg: CovarianceConfig) -> np.ndarray:
    """:func:`measurement_cov` of n measurements at once ((n, 4, 4) poses, (n,) pixel counts): (n, 6, 6), equal
    to it to the last digit (the same operations, stacked; the sigmas stay scalar ``math.exp``)."""
    T_co = np.asarray(T_co, dtype=np.float64)
    n = len(T_co)
    if not cfg.pixel_dependent:
        n_px = [cfg.constant_n_px] * n
    sig = []
    exp, isfinite = math.exp, math.isfinite
    xy_a, xy_b, z_a, z_b, rot_a, rot_b = cfg.xy_a, cfg.xy_b, cfg.z_a, cfg.z_b, cfg.rot_a, cfg.rot_b
    min_t, min_r, isotropic = cfg.min_sigma_t, cfg.min_sigma_r, cfg.translation == "isotropic"
    for npx in np.asarray(n_px, dtype=np.float64).tolist():
        if not isfinite(npx) or npx < 0:  # sigma_of_pixels, inlined (the same arithmetic)
            npx = 0.0
        s_xy = max(xy_a * exp(-xy_b * npx), min_t)
        s_z = max(z_a * exp(-z_b * npx), min_t)
        s_r = max(rot_a * exp(-rot_b * npx), min_r)
        if isotropic:
            s_xy = s_z = math.sqrt((2.0 * s_xy**2 + s_z**2) / 3.0)
        sig.append((s_xy**2, s_z**2, s_r**2))
    sig = np.array(sig, dtype=np.float64).reshape(n, 3)
    if cfg.frame == "camera":
        axis = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3))
    else:
        axis = ray_directions(T_co[:, :3, 3])
    u = (np.swapaxes(T_co[:, :3, :3], 1, 2) @ axis[:, :, None])[:, :, 0]
    cov = np.zeros((n, 6, 6))
    cov[:, 0, 0] = cov[:, 1, 1] = cov[:, 2, 2] = sig[:, 2]
    cov[:, 3:, 3:] = (sig[:, 1] - sig[:, 0])[:, None, None] * (u[:, :, None] * u[:, None, :])
    for d in (3, 4, 5):
        cov[:, d, d] += sig[:, 0]
    return cov


def camera_cov(sigma_t: float, sigma_r: float) -> np.ndarray:
    """Diagonal 6x6 covariance ``[omega; v]`` of the measured camera pose (camera frame)."""
    return np.diag([sigma_r**2] * 3 + [sigma_t**2] * 3)


def world_measurement_cov(T_co: np.ndarray, cov_obj: np.ndarray, cov_cam: np.ndarray) -> np.ndarray:
    """Covariance (object frame) of the world-frame measurement ``T_wc T_co`` when both are uncertain.

    With ``T_wc = T~_wc Exp(e_c)`` and ``T_co = T~_co Exp(e_o)``: ``T_wo = T~_wo Exp(Ad(T~_co^-1) e_c + e_o)``,
    so the camera factor of the paper, marginalised per track, adds ``Ad(T_oc) Sigma_C Ad(T_oc)^T``.
    """
    Ad = adjoint(invert(T_co))  # Ad(T_oc)
    return cov_obj + Ad @ cov_cam @ Ad.T


def world_measurement_covs(T_co: np.ndarray, cov_obj: np.ndarray, cov_cam: np.ndarray) -> np.ndarray:
    """:func:`world_measurement_cov` of n measurements at once ((n, 4, 4), (n, 6, 6)): (n, 6, 6), equal to it to
    the last digit."""
    T_co = np.asarray(T_co, dtype=np.float64)
    R = T_co[:, :3, :3]
    Rt = np.swapaxes(R, 1, 2)  # R_oc
    t = -(Rt @ T_co[:, :3, 3:4])[:, :, 0]  # t_oc, as invert()
    S = np.zeros((len(T_co), 3, 3))  # skew(t_oc)
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -t[:, 2], t[:, 1], -t[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = t[:, 2], -t[:, 1], t[:, 0]
    Ad = np.zeros((len(T_co), 6, 6))
    Ad[:, :3, :3] = Rt
    Ad[:, 3:, 3:] = Rt
    Ad[:, 3:, :3] = S @ Rt
    return cov_obj + Ad @ cov_cam @ np.swapaxes(Ad, 1, 2)


def ellipsoid_volumes(cov: np.ndarray) -> tuple[float, float]:
    """sqrt(det) of the translation and rotation 3x3 blocks of a ``[omega; v]`` covariance: (m^3, rad^3)."""
    dt = float(np.linalg.det(cov[3:, 3:]))
    dr = float(np.linalg.det(cov[:3, :3]))
    return math.sqrt(max(dt, 0.0)), math.sqrt(max(dr, 0.0))


_YAML_KEYS = ("xy_a", "xy_b", "z_a", "z_b", "rot_a", "rot_b")


def save_covariance_yaml(path: Path, cfg: CovarianceConfig) -> None:
    """Write the model constants (sigma = a exp(-b n_px); a in m or rad, b per pixel) as YAML."""
    data = {k: float(getattr(cfg, k)) for k in _YAML_KEYS}
    data.update(min_sigma_t=float(cfg.min_sigma_t), min_sigma_r=float(cfg.min_sigma_r))
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False))


def load_covariance_yaml(path: Path) -> CovarianceConfig:
    """Read constants written by ``save_covariance_yaml`` (or ``tracker fit-covariance``); unknown keys fail."""
    data = load_yaml(path)
    allowed = [*_YAML_KEYS, "min_sigma_t", "min_sigma_r"]
    for k in data:
        if k not in allowed:
            raise ConfigError(f"{path}: {k}: unknown key (allowed: {', '.join(allowed)})")
    return validate(CovarianceConfig, data, str(path))
