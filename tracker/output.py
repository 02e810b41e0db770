"""Confident output: covariance-ellipsoid volume thresholds, a score, same-label suppression."""

from __future__ import annotations

import numpy as np

from tracker.config import OutputConfig


def confidence_score(vol_t: float, vol_r: float, tau_t: float, tau_r: float) -> float:
    """Score in (0, 1]: 1 / (1 + vol_t / tau_t + vol_r / tau_r). Monotone in both covariance volumes, so BOP
    ranking prefers the better-determined tracks; tracks at the thresholds score about 1/3."""
    rt = vol_t / tau_t if tau_t > 0 else np.inf
    rr = vol_r / tau_r if tau_r > 0 else np.inf
    return float(1.0 / (1.0 + rt + rr))


def confidence_scores(vol_t: np.ndarray, vol_r: np.ndarray, tau_t: float, tau_r: float) -> np.ndarray:
    """:func:`confidence_score` for arrays of volumes."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rt = vol_t / tau_t if tau_t > 0 else np.full(np.shape(vol_t), np.inf)
        rr = vol_r / tau_r if tau_r > 0 else np.full(np.shape(vol_r), np.inf)
        return 1.0 / (1.0 + rt + rr)


def is_confident(vol_t: float, vol_r: float, cfg: OutputConfig) -> bool:
    """Both volumes (m^3, rad^3) below ``tau_t`` and ``tau_r``."""
    return bool(vol_t < cfg.tau_t and vol_r < cfg.tau_r)


def suppress(obj_ids: np.ndarray, positions: np.ndarray, scores: np.ndarray, confident: np.ndarray,
             radius: dict[int, float], scale: float = 1.0) -> np.ndarray:
    """Which tracks to output: confident ones, minus those with a more confident same-label track closer
    than the object's bounding-sphere radius (m) times ``scale``. Arrays over tracks; positions (n, 3) in m."""
    keep = np.array(confident, dtype=bool)
    order = np.argsort(-np.asarray(scores), kind="stable")
    kept: list[int] = []
    for i in order:
        if not keep[i]:
            continue
        r = radius.get(int(obj_ids[i]), 0.0) * scale
        for j in kept:
            if obj_ids[j] == obj_ids[i] and np.linalg.norm(positions[i] - positions[j]) < r:
                keep[i] = False
                break
        if keep[i]:
            kept.append(int(i))
    return keep
