"""Data association per label: hard gates, Mahalanobis distance with the measurement covariance, assignment.

Errors between a predicted track pose ``T_p`` and a measurement ``T_m`` (both 4x4 in the world, metres) are
decoupled like the paper's motion model: ``e = [rotvec(R_p^T R_m); R_p^T (t_m - t_p)]`` (``[omega; v]``, object
frame), the same order and frame as the measurement covariance.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from posecore.geometry import so3_log_batch

GATED = np.inf


def pose_errors(T_pred: np.ndarray, T_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairwise errors of n predictions (n, 4, 4) and m measurements (m, 4, 4).

    Returns ``e`` (m, n, 6) ``[omega; v]`` in each prediction's frame, translation distances (m, n) in metres
    and rotation angles (m, n) in radians.
    """
    Rp = T_pred[:, :3, :3]
    Rm = T_meas[:, :3, :3]
    R_rel = np.einsum("nji,mjk->mnik", Rp, Rm)  # R_p^T R_m
    rotvec = so3_log_batch(R_rel)
    dp = T_meas[:, None, :3, 3] - T_pred[None, :, :3, 3]
    v = np.einsum("nji,mnj->mni", Rp, dp)
    e = np.concatenate([rotvec, v], axis=2)
    # np.linalg.norm(x, axis=2) is this for real x; written out, without its argument checks
    return e, np.sqrt(np.add.reduce(dp * dp, axis=2)), np.sqrt(np.add.reduce(rotvec * rotvec, axis=2))


def gated_costs(T_pred: np.ndarray, T_meas: np.ndarray, info_meas: np.ndarray, gate_t: float,
                gate_r: float) -> np.ndarray:
    """(m, n) squared Mahalanobis distances ``e^T Sigma_m^-1 e`` with ``info_meas`` (m, 6, 6) the measurement
    information matrices; pairs outside the translation gate (m) or the rotation gate (rad) are ``inf``."""
    if len(T_pred) == 0 or len(T_meas) == 0:
        return np.full((len(T_meas), len(T_pred)), GATED)
    e, dist, ang = pose_errors(T_pred, T_meas)
    cost = np.einsum("mni,mij,mnj->mn", e, info_meas, e)
    cost[(dist > gate_t) | (ang > gate_r) | ~np.isfinite(cost)] = GATED
    return cost


def assign(cost: np.ndarray, method: str = "hungarian") -> list[tuple[int, int]]:
    """One-to-one (measurement, track) pairs among finite costs: globally minimal total cost (Hungarian) or
    nearest-first (greedy)."""
    if cost.size == 0:
        return []
    finite = np.isfinite(cost)
    if not finite.any():
        return []
    if method == "greedy":
        pairs = []
        used_m: set[int] = set()
        used_n: set[int] = set()
        for flat in np.argsort(cost, axis=None):
            i, j = divmod(int(flat), cost.shape[1])
            if not finite[i, j]:
                break
            if i in used_m or j in used_n:
                continue
            pairs.append((i, j))
            used_m.add(i)
            used_n.add(j)
        return pairs
    if method != "greedy" and (finite.sum(axis=0) <= 1).all() and (finite.sum(axis=1) <= 1).all():
        # each measurement within the gates of at most one track and each track of at most one measurement (the
        # common case): the minimal assignment takes every such pair (a pair left out would put a gated, far
        # larger cost in its place), and linear_sum_assignment's rows come sorted, as np.nonzero's
        rows, cols = np.nonzero(finite)
        return list(zip(rows.tolist(), cols.tolist(), strict=True))
    big = 1e6 * (float(cost[finite].max()) + 1.0)
    rows, cols = linear_sum_assignment(np.where(finite, cost, big))
    return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if finite[i, j]]


def assign_tiered(cost: np.ndarray, first: np.ndarray, method: str = "hungarian") -> list[tuple[int, int]]:
    """:func:`assign` in two rounds: the tracks where ``first`` (bool (n,)) holds, then the others among the
    measurements left; (measurement, track) pairs with indices into ``cost`` (m, n)."""
    first = np.asarray(first, dtype=bool)
    if first.all() or not first.any():
        return assign(cost, method)
    a, b = np.nonzero(first)[0], np.nonzero(~first)[0]
    pairs = [(i, int(a[j])) for i, j in assign(cost[:, a], method)]
    taken = {i for i, _ in pairs}
    rest = np.array([i for i in range(cost.shape[0]) if i not in taken], dtype=np.int64)
    if len(rest):
        pairs += [(int(rest[i]), int(b[j])) for i, j in assign(cost[np.ix_(rest, b)], method)]
    return pairs


def deg(x: float) -> float:
    return math.radians(x)


_NEAR_GATE = 1e-9  # rad: an angle this close to the rotation gate is decided by the full computation


def associate(T_pred: np.ndarray, T_meas: np.ndarray, info_meas: np.ndarray, gate_t: float, gate_r: float,
              method: str = "hungarian", first: np.ndarray | None = None) -> list[tuple[int, int]]:
    """(measurement, track) pairs of :func:`assign` (:func:`assign_tiered` with ``first``) over
    :func:`gated_costs`: the same pairs, in the same order.

    Hungarian assignment where every measurement is within the translation gate of at most one track and every
    track of at most one measurement (well-separated objects, the common case): the pairs are then the pairs
    within all the gates, whatever their costs (see :func:`assign`), so only the rotation gate of those pairs
    is computed, and no cost: each is finite when the information matrices are bounded (``e`` is bounded by
    the gates). An angle within ``_NEAR_GATE`` of the gate, or information matrices too large for that bound,
    take the full computation."""

    def full() -> list[tuple[int, int]]:
        cost = gated_costs(T_pred, T_meas, info_meas, gate_t, gate_r)
        return assign(cost, method) if first is None else assign_tiered(cost, first, method)

    m, n = len(T_meas), len(T_pred)
    if method == "greedy" or m == 0 or n == 0:
        return full()
    dp = T_meas[:, None, :3, 3] - T_pred[None, :, :3, 3]
    rows, cols = np.nonzero(~(np.sqrt(np.add.reduce(dp * dp, axis=2)) > gate_t))  # pose_errors' distances
    rows, cols = rows.tolist(), cols.tolist()
    if len(set(rows)) < len(rows) or len(set(cols)) < len(cols):  # a measurement or a track with two pairs
        return full()
    if rows:
        # cost = e^T info e with |e|^2 <= |rotvec|^2 + |dp|^2 <= pi^2 + gate_t^2 within the gates: finite below this
        if not 36.0 * float(np.abs(info_meas[rows]).max()) * (10.0 + gate_t * gate_t) < 1e300:
            return full()
        rotvec = so3_log_batch(np.swapaxes(T_pred[cols, :3, :3], 1, 2) @ T_meas[rows, :3, :3])
        ang = np.sqrt(np.add.reduce(rotvec * rotvec, axis=1)).tolist()
        if not all(abs(a - gate_r) > _NEAR_GATE for a in ang):  # (False for a NaN)
            return full()
        pairs = [(i, j) for i, j, a in zip(rows, cols, ang, strict=True) if a <= gate_r]
    else:
        pairs = []
    if first is None or not pairs:
        return pairs  # assign's order: by measurement, as np.nonzero's
    pattern = np.full((m, n), GATED)
    pattern[tuple(zip(*pairs, strict=True))] = 0.0
    return assign_tiered(pattern, first, method)
