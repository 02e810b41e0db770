"""Camera trajectories on a hemisphere, looking at a target point: a continuous smooth random walk, or a walk
through random keys (the authors' generator)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from synth.config import CameraPathConfig

WORLD_UP = np.array([0.0, 0.0, 1.0])


def look_at(position: np.ndarray, target: np.ndarray, up: np.ndarray = WORLD_UP) -> np.ndarray:
    """``T_wc`` of an OpenCV camera at ``position`` whose optical axis (+z) points at ``target``, image x axis
    horizontal (perpendicular to ``up``) and image y axis pointing downwards."""
    f = np.asarray(target, float) - np.asarray(position, float)
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    n = np.linalg.norm(r)
    if n < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to the up vector")
    r /= n
    d = np.cross(f, r)
    T = np.eye(4)
    T[:3, :3] = np.stack([r, d, f], axis=1)
    T[:3, 3] = position
    return T


def _smooth_walk(rng: np.random.Generator, n: int, dt: float, speed: float, tau: float) -> np.ndarray:
    """A smooth 1D signal: Gaussian-filtered white noise as velocity (unit RMS x ``speed``), integrated.

    Filtering with a kernel of ``tau`` seconds bounds the acceleration: no jumps in position or velocity.
    """
    pad = int(np.ceil(4 * tau / dt)) + 2
    noise = rng.standard_normal(n + 2 * pad)
    vel = gaussian_filter1d(noise, sigma=max(tau / dt, 1e-3), mode="wrap")[pad:pad + n]
    vel = vel / (np.std(vel) + 1e-12) * speed
    return np.concatenate([[0.0], np.cumsum(vel[:-1]) * dt])


def hemisphere_walk(cfg: CameraPathConfig, n_frames: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """``T_wc`` (n_frames, 4, 4) on a sphere of ``cfg.radius`` around ``cfg.target``, elevation kept inside
    ``cfg.elevation_deg`` by a smooth squashing function, azimuth free."""
    dt = 1.0 / fps
    speed = np.radians(cfg.angular_speed_deg)
    lo, hi = np.radians(cfg.elevation_deg)
    az = rng.uniform(0, 2 * np.pi) + _smooth_walk(rng, n_frames, dt, speed, cfg.smoothness_s)
    # elevation: a latent walk s mapped into [lo, hi] with a logistic curve (smooth, never leaves the band)
    s0 = rng.uniform(-1.0, 1.0)
    s = s0 + _smooth_walk(rng, n_frames, dt, speed * 4.0 / max(hi - lo, 1e-6), cfg.smoothness_s)
    el = lo + (hi - lo) / (1.0 + np.exp(-s)) if hi > lo else np.full(n_frames, lo)
    target = np.asarray(cfg.target, float)
    pos = target + cfg.radius * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    return np.stack([look_at(p, target) for p in pos])


def hemisphere_key_walk(cfg: CameraPathConfig, n_frames: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """``T_wc`` (n_frames, 4, 4): the authors' keyframed camera. Keys every ``cfg.key_interval_s`` s on the sphere
    of ``cfg.radius`` around ``cfg.target``; each key moves from the previous one by an angle drawn from an
    exponential distribution of mean ``cfg.key_step_deg`` (capped at 3x the mean) in a uniformly random direction
    (elevation reflected into ``cfg.elevation_deg``). Azimuth and elevation are joined by cubic splines (C2), so the
    speed varies within and between key intervals: its median / p90 ratio (~2.7) is that of the authors' camera
    paths."""
    lo, hi = cfg.elevation_deg
    key_frames = cfg.key_interval_s * fps
    n_keys = int(np.ceil(max(n_frames - 1, 1) / key_frames)) + 2
    az = [rng.uniform(0.0, 360.0)]
    el = [rng.uniform(lo, hi)]
    for _ in range(n_keys - 1):
        heading = rng.uniform(0.0, 2 * np.pi)
        # capped at 3x the mean: the exponential's rare 100+ degree steps would swing the camera by 30 deg a frame
        step = min(rng.exponential(cfg.key_step_deg), 3.0 * cfg.key_step_deg)
        # an azimuth step of d degrees moves d cos(el) degrees along the sphere: divide so the arc is `step`
        az.append(az[-1] + step * np.cos(heading) / max(np.cos(np.radians(el[-1])), 0.2))
        e = el[-1] + step * np.sin(heading)
        e = 2 * hi - e if e > hi else (2 * lo - e if e < lo else e)
        el.append(float(np.clip(e, lo, hi)))
    key_t = np.arange(n_keys) * key_frames
    t = np.arange(n_frames, dtype=float)
    a = np.radians(CubicSpline(key_t, az)(t))
    # the spline may overshoot the band between keys by a little; keep clear of the pole (look_at needs it)
    e = np.radians(np.clip(CubicSpline(key_t, el)(t), 1.0, 89.0))
    target = np.asarray(cfg.target, float)
    pos = target + cfg.radius * np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=1)
    return np.stack([look_at(p, target) for p in pos])
