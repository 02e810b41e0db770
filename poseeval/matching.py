"""bop_toolkit's greedy matching of estimates to GT instances (``pose_matching.match_poses``), vectorised over
correctness thresholds.

Per (image, object): the estimates are sorted by score, descending (a stable sort: equal scores keep file order,
as Python's ``sorted(..., reverse=True)`` in bop_toolkit), and only the top ``n_top`` are kept (BOP19: n_top =
the target's ``inst_count``, so a correct estimate with a lower score beyond inst_count never counts). In that
order each estimate takes, among the valid GT instances not matched yet, the one with the lowest error, provided
that error is strictly below the threshold (ties go to the lower gt index).
"""

from __future__ import annotations

import numpy as np


def top_estimates(scores: np.ndarray, n_top: int | None) -> np.ndarray:
    """Indices of the ``n_top`` highest scores, best first (stable for ties); ``None`` or 0 keeps all."""
    scores = np.asarray(scores, dtype=np.float64)
    if n_top == 1 and len(scores) and not np.isnan(scores).any():  # the common case, without a sort: the first
        return np.array([int(np.argmax(scores))])                   # of the highest scores, as the stable sort
    order = np.argsort(-scores, kind="stable")
    return order if not n_top else order[:n_top]


def match_greedy(errors: np.ndarray, thresholds: np.ndarray, gt_valid: np.ndarray | None = None) -> np.ndarray:
    """Greedy matching for many thresholds at once.

    ``errors``: (n_est, n_gt, n_c) errors of estimates (already in descending-score order) w.r.t. GT instances,
    one column per threshold combination ``c`` (``(n_est, n_gt)`` is broadcast to every threshold);
    ``thresholds``: (n_c,); ``gt_valid``: (n_gt,) bool, invalid GTs are never matched.
    Returns (n_est, n_c) int: the matched gt index of each estimate per threshold, -1 when unmatched.
    """
    errors = np.asarray(errors, dtype=np.float64)
    thresholds = np.asarray(thresholds, dtype=np.float64)
    if errors.ndim == 2:
        errors = np.broadcast_to(errors[:, :, None], errors.shape + (len(thresholds),))
    n_est, n_gt, n_c = errors.shape
    out = np.full((n_est, n_c), -1, dtype=np.int64)
    if n_est == 0 or n_gt == 0:
        return out
    valid = np.ones(n_gt, dtype=bool) if gt_valid is None else np.asarray(gt_valid, dtype=bool)
    if n_gt == 1:  # the common case (one instance of the object): per threshold, the first estimate below takes it
        ok = (errors[:, 0, :] < thresholds[None, :]) & valid[0]
        out[ok & (np.cumsum(ok, axis=0) == 1)] = 0
        return out
    taken = np.zeros((n_gt, n_c), dtype=bool)
    cols = np.arange(n_c)
    for i in range(n_est):
        e = errors[i]                                             # (n_gt, n_c)
        cand = (e < thresholds[None, :]) & valid[:, None] & ~taken
        masked = np.where(cand, e, np.inf)
        best = np.argmin(masked, axis=0)                          # first index of the minimum
        ok = cand[best, cols]
        out[i, ok] = best[ok]
        taken[best[ok], cols[ok]] = True
    return out


def valid_gt_mask(obj_ids: list[int], visib: list[float], inst_count: dict[int, int]) -> np.ndarray:
    """Which GT instances of an image are targets: per object, its ``inst_count`` most visible instances
    (bop_toolkit eval_calc_scores with visib_gt_min = -1, the BOP19 default; with targets built from
    ``visib_fract >= visib_min`` this is exactly the instances at or above visib_min)."""
    order = sorted(range(len(obj_ids)), key=lambda g: visib[g], reverse=True)
    left = dict(inst_count)
    valid = np.zeros(len(obj_ids), dtype=bool)
    for g in order:
        o = obj_ids[g]
        if left.get(o, 0) > 0:
            valid[g] = True
            left[o] -= 1
    return valid
