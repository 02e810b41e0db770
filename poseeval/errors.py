"""Pose error functions of the BOP benchmark (bop_toolkit ``pose_error.py``), vectorised with numpy.

Poses are 4x4 ``T_co`` (model to camera). Every function works in whatever length unit its inputs share
(the scorer passes millimetres, as bop_toolkit does, so that float rounding at thresholds matches).
Symmetries are ``(s, 4, 4)`` transforms ``S`` of the model frame (identity included), as
:func:`posebop.models.symmetry_transformations` builds them; the GT pose under a symmetry is ``T_gt @ S``.

MSSD and MSPD take the minimum over symmetries of the maximum over vertices. Both are computed exactly but with
pruning: the maximum over any subset of vertices is a lower bound of the maximum over all vertices, so symmetries
are evaluated in increasing order of that bound and the search stops once the bound reaches the best exact value
(or ``cap``: a value above every correctness threshold, where the exact error no longer matters). For MSSD the
distance is a convex function of the vertex, so its maximum over the vertices equals the maximum over the convex
hull's vertices, and passing only hull vertices is exact.
"""

from __future__ import annotations

import math

import numpy as np

# BOP19 parameters, exactly as eval_bop19_pose.py builds them (np.arange values, not rounded decimals).
VSD_TAUS = np.arange(0.05, 0.51, 0.05)
VSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)
MSSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)
MSPD_THRESHOLDS = np.arange(5, 51, 5).astype(np.float64)
VSD_DELTA_MM = 15.0

_CHUNK = 1 << 21  # max symmetries x vertices evaluated at once (memory bound)


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``(n, 3)`` points mapped by the 4x4 transform ``T``."""
    return pts @ T[:3, :3].T + T[:3, 3]


def project_points(K: np.ndarray, T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``(n, 2)`` pixel coordinates (u = fx X/Z + cx, pixel centres at integers) of model points posed by ``T``."""
    P = K @ T[:3, :]
    q = pts @ P[:, :3].T + P[:, 3]
    return q[:, :2] / q[:, 2:3]


def _sym_max_dist_3d(T_est: np.ndarray, T_gt: np.ndarray, syms: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """``(s,)``: max over ``pts`` of |T_est x - T_gt S x| for each symmetry S."""
    R_gs = T_gt[:3, :3] @ syms[:, :3, :3]                      # (s, 3, 3)
    A = T_est[:3, :3][None] - R_gs                              # (s, 3, 3)
    b = T_est[:3, 3] - T_gt[:3, 3] - syms[:, :3, 3] @ T_gt[:3, :3].T  # (s, 3)
    out = np.empty(len(syms))
    step = max(1, _CHUNK // max(1, len(pts)))
    ptsT = np.ascontiguousarray(pts.T)
    for i in range(0, len(syms), step):
        a = A[i:i + step]
        d = (a.reshape(-1, 3) @ ptsT).reshape(len(a), 3, -1) + b[i:i + step, :, None]  # (s, 3, n)
        out[i:i + step] = np.sqrt((d * d).sum(axis=1).max(axis=1))
    return out


def _sym_max_dist_2d(K: np.ndarray, T_est: np.ndarray, T_gt: np.ndarray, syms: np.ndarray,
                     pts: np.ndarray) -> np.ndarray:
    """``(s,)``: max over ``pts`` of the pixel distance between the projections of T_est x and T_gt S x."""
    proj_e = project_points(K, T_est, pts)                      # (n, 2)
    T_gs = T_gt[None] @ syms                                    # (s, 4, 4)
    P = K[None] @ T_gs[:, :3, :]                                # (s, 3, 4)
    out = np.empty(len(syms))
    step = max(1, _CHUNK // max(1, len(pts)))
    ptsT = np.ascontiguousarray(pts.T)
    ue, ve = proj_e[:, 0], proj_e[:, 1]
    for i in range(0, len(syms), step):
        p = P[i:i + step]
        q = (p[:, :, :3].reshape(-1, 3) @ ptsT).reshape(len(p), 3, -1) + p[:, :, 3:4]  # (s, 3, n)
        du = q[:, 0] / q[:, 2] - ue
        dv = q[:, 1] / q[:, 2] - ve
        out[i:i + step] = np.sqrt((du * du + dv * dv).max(axis=1))
    return out


def _subset(pts: np.ndarray, k: int = 64) -> np.ndarray:
    if len(pts) <= k:
        return pts
    return pts[np.linspace(0, len(pts) - 1, k).astype(np.int64)]


def _min_max_pruned(fn, syms: np.ndarray, pts: np.ndarray, bound_pts: np.ndarray | None, cap: float) -> float:
    """min over syms of fn(syms, pts) (a max over pts), pruned with the lower bound fn(syms, bound_pts)."""
    if len(syms) == 1 or bound_pts is None or len(bound_pts) >= len(pts):
        return float(fn(syms, pts).min())
    lb = fn(syms, bound_pts)
    order = np.argsort(lb, kind="stable")
    best = math.inf
    i = 0
    block = 8
    while i < len(order):
        if lb[order[i]] >= min(best, cap):
            break
        idx = order[i:i + block]
        idx = idx[lb[idx] < min(best, cap)]
        if len(idx):
            best = min(best, float(fn(syms[idx], pts).min()))
        i += block
    if best == math.inf:  # every bound reached the cap: any value >= cap is equivalent for scoring
        return float(lb[order[0]])
    return best


def mssd(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray, syms: np.ndarray | None = None,
         cap: float = math.inf) -> float:
    """Maximum Symmetry-aware Surface Distance: min over S of max over x of |T_est x - T_gt S x| (units of pts).

    ``pts`` may be the convex-hull vertices of the model only (exact, see module doc). Values at or above
    ``cap`` are only guaranteed to be >= cap.
    """
    syms = np.eye(4)[None] if syms is None else np.asarray(syms, dtype=np.float64)
    fn = lambda S, P: _sym_max_dist_3d(T_est, T_gt, S, P)  # noqa: E731
    return _min_max_pruned(fn, syms, pts, _subset(pts), cap)


def mspd(T_est: np.ndarray, T_gt: np.ndarray, K: np.ndarray, pts: np.ndarray, syms: np.ndarray | None = None,
         cap: float = math.inf) -> float:
    """Maximum Symmetry-aware Projection Distance in pixels: min over S of max over x of |proj(T_est x) -
    proj(T_gt S x)|, with all model vertices ``pts`` (as bop_toolkit). Values >= ``cap`` are only bounds."""
    syms = np.eye(4)[None] if syms is None else np.asarray(syms, dtype=np.float64)
    fn = lambda S, P: _sym_max_dist_2d(K, T_est, T_gt, S, P)  # noqa: E731
    return _min_max_pruned(fn, syms, pts, _subset(pts), cap)


def add(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray) -> float:
    """ADD (Hinterstoisser et al.): mean over vertices of |T_est x - T_gt x| (units of pts)."""
    d = transform_points(T_est, pts) - transform_points(T_gt, pts)
    return float(np.sqrt(np.einsum("ni,ni->n", d, d)).mean())


def adds(T_est: np.ndarray, T_gt: np.ndarray, pts: np.ndarray) -> float:
    """ADD-S / ADI: mean over GT-posed vertices of the distance to the nearest estimate-posed vertex."""
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(transform_points(T_est, pts)).query(transform_points(T_gt, pts), k=1)
    return float(dist.mean())


def auc(errors: np.ndarray, max_threshold: float, steps: int = 1000) -> float:
    """Area under the accuracy-vs-threshold curve on [0, max_threshold], normalised to [0, 1] (the ADD(-S) AUC
    of PoseCNN / YCB-Video, e.g. max_threshold 0.1 m). Missing estimates should be passed as ``inf``."""
    errors = np.sort(np.asarray(errors, dtype=np.float64))
    if errors.size == 0:
        return 0.0
    ths = np.linspace(0.0, max_threshold, steps + 1)
    acc = np.searchsorted(errors, ths, side="right") / errors.size
    return float(np.trapezoid(acc, ths) / max_threshold)


def overlapping_sphere_projections(radius: float, t1: np.ndarray, t2: np.ndarray) -> bool:
    """bop_toolkit's approximate test whether the image projections of two spheres of ``radius`` overlap."""
    if t1[2] == 0 or t2[2] == 0:
        return False
    proj1 = (t1 / t1[2])[:2]
    proj2 = (t2 / t2[2])[:2]
    return bool(np.linalg.norm(proj1 - proj2) < radius * (1.0 / t1[2] + 1.0 / t2[2]))


def depth_to_distance(depth: np.ndarray, K: np.ndarray, offset: tuple[int, int] = (0, 0)) -> np.ndarray:
    """Distance along the ray from the camera centre, from planar depth (same unit; 0 stays 0).

    ``depth`` may be a crop whose top-left pixel is ``offset = (u0, v0)`` of the full image (bop_toolkit's
    ``depth_im_to_dist_im_fast``: sqrt((x d)^2 + (y d)^2 + d^2), x = (u - cx) / fx, y = (v - cy) / fy).
    """
    h, w = depth.shape
    xs = (np.arange(offset[0], offset[0] + w) - K[0, 2]) / np.float64(K[0, 0])
    ys = (np.arange(offset[1], offset[1] + h) - K[1, 2]) / np.float64(K[1, 1])
    d = depth.astype(np.float64)
    return np.sqrt((xs[None, :] * d) ** 2 + (ys[:, None] * d) ** 2 + d ** 2)


def vsd(depth_est: np.ndarray, depth_gt: np.ndarray, depth_scene: np.ndarray, K: np.ndarray, delta: float,
        taus: np.ndarray, diameter: float, offset: tuple[int, int] = (0, 0)) -> np.ndarray:
    """Visible Surface Discrepancy for each tau (bop_toolkit ``vsd`` with ``visib_mode='bop19'``, cost 'step',
    normalised by diameter): returns ``(len(taus),)`` errors in [0, 1].

    ``depth_est`` / ``depth_gt``: rendered model depth (planar z, 0 = no surface) at the estimated / GT pose;
    ``depth_scene``: the test depth image; all the same crop (top-left ``offset`` in the full image) and the same
    length unit as ``delta`` and ``diameter`` (millimetres in bop_toolkit). The crop must contain both renders'
    whole silhouettes (pixels outside them do not enter the masks). Union empty -> error 1 for every tau.
    """
    return vsd_from_distances(depth_to_distance(depth_est, K, offset), depth_to_distance(depth_gt, K, offset),
                              depth_to_distance(depth_scene, K, offset), delta, taus, diameter)


def vsd_from_distances(dist_est: np.ndarray, dist_gt: np.ndarray, dist_test: np.ndarray, delta: float,
                       taus: np.ndarray, diameter: float) -> np.ndarray:
    """:func:`vsd` from the three maps already turned into distances along the ray (:func:`depth_to_distance`,
    a per-pixel operation: the evaluator converts each render and each part of the scene depth once and crops)."""
    t32 = dist_test.astype(np.float32)
    test_missing = dist_test == 0
    visib_gt = ((dist_gt.astype(np.float32) - t32 <= delta) | test_missing) & (dist_gt > 0)
    visib_est = ((dist_est.astype(np.float32) - t32 <= delta) | test_missing) & (dist_est > 0)
    visib_est |= visib_gt & (dist_est > 0)
    inter = visib_gt & visib_est
    union_count = int(np.count_nonzero(visib_gt | visib_est))
    taus = np.asarray(taus, dtype=np.float64)
    if union_count == 0:
        return np.ones(len(taus))
    comp_count = union_count - int(np.count_nonzero(inter))
    dists = np.abs(dist_gt[inter] - dist_est[inter]) / diameter
    costs = (dists[None, :] >= taus[:, None]).sum(axis=1)
    return (costs + comp_count) / float(union_count)
