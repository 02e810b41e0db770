"""Perception in the loop: the time-stamped camera-pose buffer (the paper's synchronisation of ``T_wc`` with the
image an estimate came from), the occluding sheet's pose, and the estimator's per-image input computed from the
rendered frame (ground truth, visibility, truncation, blur) for ``synth.measure.simulator``."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from pandaloop.config import OccluderConfig, OcclusionPhase
from posecore.geometry import pinhole_matrix


class PoseBuffer:
    """The newest ``maxlen`` measured camera poses with their time stamps (the encoder rate, 1 kHz).
    :meth:`at` returns the pose whose stamp is closest to the asked time, so an estimate that arrives
    ``latency`` s after its image is paired with the camera pose of the image's time, not of its arrival."""

    def __init__(self, maxlen: int):
        self._t: deque[float] = deque(maxlen=int(maxlen))
        self._T: deque[np.ndarray] = deque(maxlen=int(maxlen))

    def push(self, t: float, T_wc: np.ndarray) -> None:
        if self._t and t <= self._t[-1]:
            raise ValueError(f"PoseBuffer: time stamps must increase ({t} after {self._t[-1]})")
        self._t.append(float(t))
        self._T.append(np.array(T_wc, float))

    def __len__(self) -> int:
        return len(self._t)

    def at(self, t: float) -> tuple[float, np.ndarray]:
        """``(stamp, T_wc)`` of the buffered pose closest in time to ``t``; LookupError when empty or when ``t``
        is older than the buffer (the pose is gone: make the buffer longer than the estimator's latency)."""
        if not self._t:
            raise LookupError("PoseBuffer: empty")
        ts = np.fromiter(self._t, float, len(self._t))
        if t < ts[0] - 0.5 * (ts[1] - ts[0] if len(ts) > 1 else 0.0):
            raise LookupError(f"PoseBuffer: t = {t} is older than the buffer (from {ts[0]})")
        k = int(np.argmin(np.abs(ts - t)))
        return float(ts[k]), self._T[k].copy()


def cover_at(phases: tuple[OcclusionPhase, ...], t: float) -> float:
    """Fraction of the target the sheet is scripted to cover at ``t``: ramps over ``slide_s`` in and out."""
    c = 0.0
    for p in phases:
        if p.start - p.slide_s <= t <= p.end + p.slide_s:
            if t < p.start:
                f = 1.0 - (p.start - t) / p.slide_s if p.slide_s > 0 else 1.0
            elif t > p.end:
                f = 1.0 - (t - p.end) / p.slide_s if p.slide_s > 0 else 1.0
            else:
                f = 1.0
            c = max(c, p.cover * f)
    return c


def phase_of(cover: float) -> int:
    """0 visible (no sheet), 1 partial, 2 occluded (the sheet fully in front)."""
    return 0 if cover <= 0.0 else (2 if cover >= 0.999 else 1)


PHASES = ("visible", "partial", "occluded")


def sheet_pose(cfg: OccluderConfig, cover: float, p_o: np.ndarray, T_wc: np.ndarray, radius: float
               ) -> np.ndarray | None:
    """``T_w_sheet`` (its z axis = normal) for the scripted ``cover``: on the line from the target centre
    ``p_o`` to the camera, ``cfg.distance`` from the target, slid along the camera's x axis so that its edge
    covers ``cover`` of the target's shadow (radius ``radius`` m) on the sheet; None when ``cover`` is 0."""
    if cover <= 0.0:
        return None
    u = T_wc[:3, 3] - p_o
    dist = float(np.linalg.norm(u))
    if dist <= cfg.distance:
        return None
    u /= dist
    x = T_wc[:3, 0] - (T_wc[:3, 0] @ u) * u
    x /= max(np.linalg.norm(x), 1e-9)
    y = np.cross(u, x)
    rho = radius * (dist - cfg.distance) / dist * 1.3  # shadow radius on the sheet, with a margin
    edge = rho * (2.0 * cover - 1.0)  # the sheet's leading (+x) edge: -rho nothing hidden, +rho all hidden
    centre = p_o + cfg.distance * u + (edge - 0.5 * cfg.size[0]) * x
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, u], axis=1)
    T[:3, 3] = centre
    return T


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: ``K`` (3x3), image size."""

    K: np.ndarray
    width: int
    height: int


def intrinsics(width: int, height: int, fov_y_deg: float) -> Intrinsics:
    """Square pixels, principal point at the image centre."""
    f = 0.5 * height / math.tan(math.radians(fov_y_deg) / 2.0)
    return Intrinsics(pinhole_matrix(f, f, width / 2.0, height / 2.0), width, height)


def project(K: np.ndarray, p_c: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of camera-frame points (n, 3); points behind the camera give NaN."""
    p_c = np.atleast_2d(p_c)
    z = p_c[:, 2:3]
    uv = (p_c @ K.T)[:, :2] / np.where(z > 1e-6, z, np.nan)
    return uv
