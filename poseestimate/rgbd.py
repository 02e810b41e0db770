"""The RGB-D method (``--method rgbd``): the RGB method's poses checked and refined against the observed depth, and
depth-based hypotheses for the objects the features miss.

Per frame:

1. The RGB method's estimates (:mod:`poseestimate.rgb`).
2. Each is refined by point-to-plane ICP (:mod:`poseestimate.icp`) of the model's visible points (the render's
   depth at the pose, back-projected) against the observed points, then checked: where its render is drawn, the
   observed depth must agree (support) and must not lie behind the rendered surface (a see-through: the object
   cannot be there). Poses that fail are dropped.
3. Depth segments left unexplained: valid depth pixels off the dominant plane (the table, by RANSAC), outside the
   kept estimates' renders, split at depth edges into connected segments; each gets the best depth hypothesis
   of :mod:`poseestimate.hypotheses` (model by colour, orientation search, ICP, texture, the depth check of
   step 2), kept when it fits well enough (``min_fit``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from poseestimate.hypotheses import HypothesisSearch
from poseestimate.icp import icp_point_to_plane, normal_map, point_map
from poseestimate.rgb import FrameEstimate, RgbEstimator, RgbSettings
from poseestimate.templates import TemplateSet


@dataclass(frozen=True)
class RgbdSettings:
    """Parameters of the RGB-D method (defaults: what results/estimator.md was measured with)."""

    rgb: RgbSettings = field(default_factory=RgbSettings)
    icp_points: int = 500  # model points per ICP
    tau_m: float = 0.01  # depth agreement: |observed - rendered| below this (m) is support
    tau_rel: float = 0.01  # ... plus this share of the distance (the sensor's noise grows with it)
    min_support: float = 0.5  # share of the render's pixels (with observed depth) that must agree
    max_see_through: float = 0.15  # share of them where the observed surface lies behind the rendered one
    plane_m: float = 0.008  # RANSAC: table-plane inlier distance
    plane_min_frac: float = 0.15  # the dominant plane is the table when it holds this share of the depth pixels
    edge_rel: float = 0.02  # neighbours further apart in depth than this share of the distance: a depth edge
    min_segment_px: int = 250  # smaller unexplained segments are left alone
    max_segments: int = 8  # per frame, the largest first
    hyp_models: int = 3  # models tried per segment (the best by colour)
    hyp_sim_frac: float = 0.75  # ... those whose colour similarity is at least this share of the best one's
    hyp_icp_points: int = 250  # model points per ICP of a hypothesis
    hyp_directions: int = 60  # orientations: view directions x in-plane turns
    hyp_rolls: int = 8
    hyp_icp: int = 4  # coarse orientations refined by ICP per model
    hyp_render: int = 3  # of their 24 principal-axis turns each, the best by texture refined again
    min_cover: float = 0.5  # a hypothesis' render must cover this share of its segment
    min_fit: float = 0.2  # a hypothesis fitting worse is dropped (chosen on tuning scenes 0-2)
    hyp_score: float = 0.5  # depth hypotheses: score = this x their fit (below the RGB method's verified ones)


class RgbdEstimator:
    """The RGB method plus what the depth stage reuses: the hypothesis search (model samples, colour
    histograms, orientations) and the RGB method's renderer."""

    def __init__(self, templates: TemplateSet, models: dict[int, Any], K: np.ndarray, width: int, height: int,
                 settings: RgbdSettings | None = None) -> None:
        self.s = settings = settings or RgbdSettings()
        rgb_settings = settings.rgb
        self.rgb = RgbEstimator(templates, models, K, width, height, rgb_settings)
        if self.rgb.scene is None:  # the depth stage renders: the renderer exists even without refinement
            from poserender.alone import ModelScene

            self.rgb.scene = ModelScene(models, self.rgb.K, width, height)
        self.K = self.rgb.K
        self.width, self.height = int(width), int(height)
        self.diameter = self.rgb.diameter
        self.search = HypothesisSearch(models, self.K, self.width, self.height, settings)
        self._rng_seed = 0  # the table plane's RANSAC: every frame draws the same way, so runs repeat exactly

    def close(self) -> None:
        self.rgb.close()

    # ---- the render at a pose and its agreement with the observed depth --------------------------------------
    def _render(self, obj_id: int, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.rgb.scene.render(obj_id, T)

    def _agreement(self, ren: np.ndarray, obs: np.ndarray) -> tuple[float, float, int]:
        """(support, see-through, pixels): shares of the render's pixels with observed depth where it agrees and
        where the observed surface lies behind the rendered one."""
        m = (ren > 0) & (obs > 0)
        n = int(m.sum())
        if n == 0:
            return 0.0, 1.0, 0
        r, o = ren[m], obs[m]
        tau = self.s.tau_m + self.s.tau_rel * r
        return float(np.mean(np.abs(o - r) < tau)), float(np.mean(o > r + tau)), n

    def _visible_points(self, T: np.ndarray, ren: np.ndarray) -> np.ndarray:
        """Model-frame points of the render's pixels (at most ``icp_points``, evenly strided)."""
        vs, us = np.nonzero(ren > 0)
        step = max(1, len(us) // self.s.icp_points)
        vs, us = vs[::step], us[::step]
        z = ren[vs, us]
        p = np.column_stack([(us - self.K[0, 2]) / self.K[0, 0] * z, (vs - self.K[1, 2]) / self.K[1, 1] * z, z])
        return (p - T[:3, 3]) @ T[:3, :3]

    # ---- one frame ------------------------------------------------------------------------------------------
    def estimate(self, rgb: np.ndarray, depth: np.ndarray) -> list[FrameEstimate]:
        """Detections in one RGB image (H, W, 3 uint8) with its depth (H, W, m; 0 = no measurement)."""
        from scipy.spatial import cKDTree

        P = point_map(depth, self.K)
        N = normal_map(P)
        valid = (depth > 0) & (np.linalg.norm(N, axis=2) > 0)
        tgt_all, tgt_n_all = P[valid], N[valid]
        tree = cKDTree(tgt_all) if len(tgt_all) else None
        kept: list[FrameEstimate] = []
        explained = np.zeros(depth.shape, bool)
        for e in self.rgb.estimate(rgb):
            if tree is None:
                break
            res = self._refine_checked(e.obj_id, e.T_co, depth, tree, tgt_all, tgt_n_all)
            if res is None:
                continue
            T, ren, _ = res
            kept.append(FrameEstimate(e.obj_id, T, e.score, e.inliers))
            explained |= ren > 0
        kept = self.rgb._suppress(kept)
        kept += self._depth_hypotheses(rgb, depth, P, N, valid, explained, {e.obj_id for e in kept})
        kept = self.rgb._suppress(kept)
        self.rgb._visibility(kept)
        return kept

    def _refine_checked(self, obj_id: int, T: np.ndarray, depth: np.ndarray, tree, tgt: np.ndarray,
                        tgt_n: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
        """ICP from ``T`` (twice, re-rendering the visible points), then the depth check: ``(T, render depth,
        support)`` or None when the pose disagrees with the observed depth."""
        for _ in range(2):
            ren = self._render(obj_id, T)[1]
            if not (ren > 0).any():
                return None
            src = self._visible_points(T, ren)
            r = icp_point_to_plane(src, T, tree, tgt, tgt_n)
            # ICP that moves a pose far was led by another surface: keep the pose it started from
            if np.isfinite(r.rmse) and np.linalg.norm(r.T[:3, 3] - T[:3, 3]) < 0.3 * self.diameter[obj_id]:
                T = r.T
        ren = self._render(obj_id, T)[1]
        support = self._check(ren, depth)
        return None if support is None else (T, ren, support)

    def _check(self, ren: np.ndarray, depth: np.ndarray) -> float | None:
        """The depth check of a render: its support, or None when it fails."""
        support, see, n = self._agreement(ren, depth)
        if n < 20 or support < self.s.min_support or see > self.s.max_see_through:
            return None
        return support

    # ---- depth hypotheses -----------------------------------------------------------------------------------
    def _table_plane(self, P: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Pixels on the dominant plane (RANSAC, seeded), when it is large enough to be the table."""
        pts = P[valid]
        out = np.zeros(valid.shape, bool)
        if len(pts) < 100:
            return out
        rng = np.random.default_rng(self._rng_seed)
        sub = pts[rng.choice(len(pts), size=min(3000, len(pts)), replace=False)]
        best, best_n = None, 0
        for _ in range(150):
            a, b, c = sub[rng.choice(len(sub), 3, replace=False)]
            n = np.cross(b - a, c - a)
            nn = np.linalg.norm(n)
            if nn < 1e-9:
                continue
            n /= nn
            k = int(np.sum(np.abs((sub - a) @ n) < self.s.plane_m))
            if k > best_n:
                best, best_n = (n, a), k
        if best is None or best_n < self.s.plane_min_frac * len(sub):
            return out
        n, a = best
        out[valid] = np.abs((pts - a) @ n) < self.s.plane_m
        return out

    def _segments(self, depth: np.ndarray, free: np.ndarray) -> list[np.ndarray]:
        """Connected segments (pixel masks) of ``free``, split at depth edges, largest first."""
        import cv2

        z = depth
        edge = np.zeros(z.shape, bool)
        dzx = np.abs(np.diff(z, axis=1)) > self.s.edge_rel * np.maximum(z[:, 1:], z[:, :-1])
        dzy = np.abs(np.diff(z, axis=0)) > self.s.edge_rel * np.maximum(z[1:], z[:-1])
        edge[:, 1:] |= dzx
        edge[:, :-1] |= dzx
        edge[1:] |= dzy
        edge[:-1] |= dzy
        m = (free & ~edge).astype(np.uint8)
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=4)
        order = [i for i in np.argsort(-stats[:, cv2.CC_STAT_AREA]) if i != 0
                 and stats[i, cv2.CC_STAT_AREA] >= self.s.min_segment_px]
        return [lab == i for i in order[:self.s.max_segments]]

    def _depth_hypotheses(self, rgb: np.ndarray, depth: np.ndarray, P: np.ndarray, N: np.ndarray,
                          valid: np.ndarray, explained: np.ndarray, found: set[int]) -> list[FrameEstimate]:
        import cv2

        explained = cv2.dilate(explained.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        free = valid & ~explained & ~self._table_plane(P, valid)
        out: list[FrameEstimate] = []
        found = set(found)
        for seg in self._segments(depth, free):
            h = self.search.best(rgb, depth, P, N, seg, found, self._render, self._check)
            if h is not None:
                out.append(h)
                found.add(h.obj_id)
        return out
