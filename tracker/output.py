"""Confident output: covariance-ellipsoid volume thresholds, a score, same-label suppression."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from tracker.config import OutputConfig


def ellipsoid_volumes(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sqrt(det) of the translation and rotation 3x3 blocks of ``[omega; v]`` covariances (n, 6, 6): (vol_t
    (n,) in m^3, vol_r (n,) in rad^3), the volumes the output thresholds bound."""
    vt = np.sqrt(np.maximum(np.linalg.det(cov[:, 3:, 3:]), 0.0))
    vr = np.sqrt(np.maximum(np.linalg.det(cov[:, :3, :3]), 0.0))
    return vt, vr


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


def preference_order(scores: np.ndarray, n_meas: np.ndarray | None = None) -> np.ndarray:
    """Track indices, preferred first: the higher score (stable for ties), or with ``n_meas`` the one with more
    measurements, the score breaking ties; the order both same-label rules keep tracks in."""
    if n_meas is None:
        return np.argsort(-np.asarray(scores), kind="stable")
    return np.lexsort((-np.asarray(scores), -np.asarray(n_meas)))


def _closer_than(positions: np.ndarray, i: int, j: int, r: float, viewpoint: np.ndarray | None = None,
                 r_sight: float = 0.0) -> bool:
    """The same-label rule's one test: track ``i`` within ``r`` (m) of track ``j``, or (with ``viewpoint``, the
    camera centre, and ``r_sight`` > 0) the nearer of the two within ``r_sight`` of the line of sight through
    the farther one's centre."""
    if np.linalg.norm(positions[i] - positions[j]) < r:
        return True
    if viewpoint is None or r_sight <= 0.0:
        return False
    a, b = positions[i] - viewpoint, positions[j] - viewpoint
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    near, far, n_far = (a, b, nb) if na <= nb else (b, a, na)
    return bool(n_far > 0.0 and np.linalg.norm(np.cross(near, far)) < r_sight * n_far)


def close_pairs(obj_ids: np.ndarray, positions: np.ndarray, radius: Mapping[int, float], scale: float = 1.0,
                viewpoint: np.ndarray | None = None, sight_scale: float = 0.0) -> list[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j``, of tracks of one label closer than its radius times ``scale`` (or, with
    ``viewpoint`` and ``sight_scale`` > 0, on one line of sight within the radius times ``sight_scale``): the
    only ones same-label suppression acts on. Where no pair has both tracks confident, :func:`suppress` keeps
    every confident track whatever the scores (what lets a threshold sweep skip it)."""
    obj = np.asarray(obj_ids)
    pairs = []
    for i in range(len(obj)):
        rad = radius.get(int(obj[i]), 0.0)
        for j in range(i + 1, len(obj)):
            if obj[j] == obj[i] and _closer_than(positions, i, j, rad * scale, viewpoint, rad * sight_scale):
                pairs.append((i, j))
    return pairs


def suppress(obj_ids: np.ndarray, positions: np.ndarray, scores: np.ndarray, confident: np.ndarray,
             radius: dict[int, float], scale: float = 1.0, n_meas: np.ndarray | None = None,
             viewpoint: np.ndarray | None = None, sight_scale: float = 0.0) -> np.ndarray:
    """Which tracks to output: confident ones, minus those with a preferred same-label track closer than the
    object's bounding-sphere radius (m) times ``scale`` (or, with ``viewpoint``, the camera centre, and
    ``sight_scale`` > 0, on one line of sight with it: the nearer centre within the radius times
    ``sight_scale`` of the line through the farther one's). Preferred: the more confident (higher score); with
    ``n_meas`` (measurements per track) the one with more measurements first, the score breaking ties. Arrays
    over tracks; positions (n, 3) and ``viewpoint`` (3,) in m, one frame."""
    keep = np.array(confident, dtype=bool)
    kept: list[int] = []
    for i in preference_order(scores, n_meas):
        if not keep[i]:
            continue
        rad = radius.get(int(obj_ids[i]), 0.0)
        for j in kept:
            if obj_ids[j] == obj_ids[i] and _closer_than(positions, i, j, rad * scale, viewpoint, rad * sight_scale):
                keep[i] = False
                break
        if keep[i]:
            kept.append(int(i))
    return keep


def limit_instances(obj_ids: np.ndarray, valid: np.ndarray, scores: np.ndarray, instances: Mapping[int, int],
                    n_meas: np.ndarray | None = None) -> np.ndarray:
    """``valid`` minus, per label, the tracks beyond the number of instances of that label the scene holds
    (``instances``: obj_id -> count; a label not in it has none), the preferred first: the more confident, or
    with ``n_meas`` the one with more measurements (the score breaking ties), as in :func:`suppress`. A scene
    with one can holds one can: a second valid track of it is a wrong one (a gross error that started its own
    track, often at the wrong depth along the same view ray), so it need not be output."""
    keep = np.array(valid, dtype=bool)
    used: dict[int, int] = {}
    for i in preference_order(scores, n_meas):
        if keep[i]:
            o = int(obj_ids[i])
            used[o] = used.get(o, 0) + 1
            keep[i] = used[o] <= instances.get(o, 0)
    return keep


def output_flags(obj_ids: np.ndarray, positions: np.ndarray, vol_t: np.ndarray, vol_r: np.ndarray,
                 scores: np.ndarray, cfg: OutputConfig, radius: Mapping[int, float] | None,
                 vol_t_last: np.ndarray | None = None, vol_r_last: np.ndarray | None = None,
                 age_s: np.ndarray | None = None, n_meas: np.ndarray | None = None,
                 instances: Mapping[int, int] | None = None, viewpoint: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(confident, valid) per track: the tracker's output rule, one owner for ``Tracker.predict`` and for
    re-thresholding stored runs. Arrays over tracks: volumes (m^3, rad^3) at the output time; positions (n, 3)
    in m. ``confident``: both volumes under ``tau_t`` / ``tau_r``, or, with ``cfg.hold_s > 0``, the volumes at
    the track's last measured state (``vol_*_last``) under them, that state at most ``hold_s`` old (``age_s``,
    s) and the track established (``n_meas >= cfg.hold_min_meas``): a track holds its output through short runs
    of missed detections instead of flickering off and on (young tracks are not held: most of them start from
    gross errors that end); with ``cfg.min_meas > 0`` only tracks with that many measurements (``n_meas``) are
    confident, so an unconfirmed track neither outputs nor suppresses. ``valid``: confident minus same-label
    suppression (when ``cfg.suppress`` and ``radius``; the preference ``cfg.suppress_prefer``: ``confidence`` or
    ``measurements``, which needs ``n_meas``; with ``cfg.suppress_line_of_sight`` > 0 and ``viewpoint``, the
    world position of the camera, tracks on one line of sight count as duplicates too) and, with ``instances``
    (obj_id -> how many of it the scene holds, as a BOP targets list tells a method), at most that many per
    label (:func:`limit_instances`)."""
    conf = (vol_t < cfg.tau_t) & (vol_r < cfg.tau_r)
    if cfg.hold_s > 0.0 and vol_t_last is not None and vol_r_last is not None and age_s is not None:
        # the tolerance: stamps like k / 30 s do not difference exactly, and hold_s = 0.1 means 3 frames
        held = (vol_t_last < cfg.tau_t) & (vol_r_last < cfg.tau_r) & (age_s <= cfg.hold_s + 1e-9)
        if n_meas is not None:
            held &= np.asarray(n_meas) >= cfg.hold_min_meas
        conf = conf | held
    if cfg.min_meas > 0:
        if n_meas is None:
            raise ValueError("output.min_meas needs the tracks' measurement counts (n_meas)")
        conf = conf & (np.asarray(n_meas) >= cfg.min_meas)
    prefer = n_meas if cfg.suppress_prefer == "measurements" else None
    valid = conf
    if cfg.suppress and radius is not None:
        valid = suppress(obj_ids, positions, scores, conf, radius, cfg.suppress_radius_scale, prefer, viewpoint,
                         cfg.suppress_line_of_sight)
    if instances is not None:
        valid = limit_instances(obj_ids, valid, scores, instances, prefer)
    return conf, valid
