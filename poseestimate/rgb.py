"""The RGB method (``--method sift``): object detection and 6D pose from one RGB image, with no learned weights.

Per frame: SIFT features of the image are matched (FLANN, all templates of all models at once) against the
template features, each with the model point it sees; a match is kept when it is clearly better than the best
match to any OTHER object (Lowe's ratio test taken across objects: neighbouring views of the same object hold
the same feature, a ratio within one object would reject exactly the good matches). Per object, PnP-RANSAC on
its matches gives a hypothesis; its inliers are removed and RANSAC runs again for further instances. Each
hypothesis is then refined by render-and-compare on features: the object is rendered at the current pose by the
project's renderer, SIFT features of the render (with their model points from the rendered depth) are matched to
the image features nearby, and the pose is re-solved (RANSAC + Levenberg-Marquardt), a few times. Score: from
the inlier support of the last round. Visible pixels: the estimate's own silhouette (the projected model's hull)
minus what nearer estimates cover.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from posecore.geometry import convex_hull_points, relative_rotation_angle
from poseestimate.templates import TemplateSet, crop_to_object, features_with_points, make_sift


@dataclass(frozen=True)
class RgbSettings:
    """Parameters of the RGB method (defaults: what results/estimator.md was measured with)."""

    features: int = 2500  # SIFT features per frame at most
    upscale: float = 1.0  # the frame is resized by this factor before SIFT (small, far objects: more features)
    contrast: float = 0.02  # SIFT contrast threshold (OpenCV's default 0.04 finds few features on these textures)
    ratio: float = 0.9  # Lowe's ratio, against the best match to another object
    knn: int = 6  # neighbours looked at per feature (the best of another object must be among them)
    flann_checks: int = 48
    ransac_px: float = 6.0  # PnP-RANSAC inlier threshold
    ransac_iters: int = 300
    pnp: str = "p3p"  # RANSAC's minimal solver: epnp, sqpnp, p3p or ap3p
    min_matches: int = 8  # an object with fewer matches is not tried
    min_inliers: int = 6  # a template hypothesis with fewer inliers is not refined
    min_verified: int = 12  # an estimate needs this many inliers after the refinement (render-and-compare)
    min_spread_px: float = 12.0  # inliers must not all sit in one spot (std of their image positions)
    max_instances: int = 3  # per object and frame
    refine_iters: int = 2  # render-and-compare rounds
    refine_enough: int = 40  # no further round once one has this many inliers (0: every round)
    refine_radius_px: float = 12.0  # a render feature matches image features this close to it only
    refine_ratio: float = 0.85
    refine_px: float = 2.0  # inlier threshold of the refinement
    refine_max_move: float = 0.5  # x diameter: the refinement may move the template pose this far at most
    refine_max_deg: float = 30.0  # and turn it this much (a planar face: the template pose may be its mirror)
    score_scale: float = 25.0  # score = 1 - exp(-inliers / score_scale)
    duplicate_frac: float = 0.3  # two estimates closer than this x the smaller diameter: keep the better one


@dataclass
class FrameEstimate:
    """One detection: object, pose ``T_co`` (m), score in [0, 1), inliers, visible pixels and box [x, y, w, h]."""

    obj_id: int
    T_co: np.ndarray
    score: float
    inliers: int
    n_px: float = 0.0
    bbox: tuple[int, int, int, int] = (-1, -1, -1, -1)


def _pose(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    import cv2

    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = np.asarray(tvec).reshape(3)
    return T


def _rt(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    return cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))[0], T[:3, 3].reshape(3, 1).copy()


def project(K: np.ndarray, T_co: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = pts @ T_co[:3, :3].T + T_co[:3, 3]
    z = np.maximum(p[:, 2:3], 1e-6)
    return (p[:, :2] / z) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


class RgbEstimator:
    """Holds what every frame reuses: the FLANN index of all template descriptors, the model hulls, a SIFT
    detector and (for the refinement) a :class:`poserender.alone.ModelScene` at the dataset's camera."""

    def __init__(self, templates: TemplateSet, models: dict[int, Any], K: np.ndarray, width: int, height: int,
                 settings: RgbSettings | None = None) -> None:
        import cv2

        self.s = settings = settings or RgbSettings()
        self.tpl = templates
        self.K = np.asarray(K, float)
        self.width, self.height = int(width), int(height)
        self.sift = make_sift(settings.features, settings.contrast)
        self.render_sift = make_sift(0, settings.contrast)
        self._desc = templates.desc.astype(np.float32)
        # randomised kd-trees: the seed is OpenCV's global RNG, fixed here so that runs repeat exactly. The index
        # itself (not a DescriptorMatcher): its search answers with arrays, not one Python object per neighbour
        cv2.setRNGSeed(0)
        self.flann = cv2.flann_Index(self._desc, {"algorithm": 1, "trees": 4})
        self._tpl_obj = np.asarray(templates.obj)
        self.diameter = {oid: float(m.diameter) for oid, m in models.items()}
        # the silhouette of an estimate: the convex hull of its projected vertices (a few hundred points)
        self.hull, self.box_pts = {}, {}
        for oid, m in models.items():
            v = np.asarray(m.vertices, float)
            step = max(1, len(v) // 400)
            self.hull[oid] = v[::step]
            self.box_pts[oid] = convex_hull_points(v)  # the render window of the refinement: all of the object
        self._flag = {"epnp": cv2.SOLVEPNP_EPNP, "sqpnp": cv2.SOLVEPNP_SQPNP, "p3p": cv2.SOLVEPNP_P3P,
                      "ap3p": cv2.SOLVEPNP_AP3P}[settings.pnp]
        self.scene = None
        if settings.refine_iters > 0:
            from poserender.alone import ModelScene

            self.scene = ModelScene(models, self.K, self.width, self.height)

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None

    # ---- matching -------------------------------------------------------------------------------------------
    def _matches(self, desc: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Per object: (image feature indices, template feature indices) passing the cross-object ratio test."""
        idx, d2 = self.flann.knnSearch(desc.astype(np.float32), self.s.knn, params={"checks": self.s.flann_checks})
        idx = np.asarray(idx, np.int64)
        ok = (idx >= 0).all(axis=1)
        idx, dist = idx[ok], np.sqrt(np.asarray(d2, np.float32)[ok]).astype(np.float64)
        q_all = np.nonzero(ok)[0]
        obj = self._tpl_obj[idx]
        # Only the nearest neighbour's object can pass: any other object's best is no nearer than the nearest, so
        # it fails d < ratio * (that nearest). Its rival: the first neighbour of another object, else the k-th.
        other = obj != obj[:, :1]
        first = np.where(other.any(axis=1), other.argmax(axis=1), idx.shape[1] - 1)
        rival = dist[np.arange(len(dist)), first]
        keep = dist[:, 0] < self.s.ratio * rival
        q, t, o = q_all[keep], idx[keep, 0], obj[keep, 0]
        return {int(k): (q[o == k], t[o == k]) for k in np.unique(o)}

    def _pnp(self, obj_pts: np.ndarray, img_pts: np.ndarray, px: float, guess: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray] | None:
        """PnP-RANSAC then LM on the inliers: ``(T_co, inlier indices)`` or None."""
        import cv2

        if len(obj_pts) < 6:
            return None
        kw = {}
        if guess is not None:
            r, t = _rt(guess)
            kw = {"rvec": r, "tvec": t, "useExtrinsicGuess": True}
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj_pts.astype(np.float64), img_pts.astype(np.float64), self.K, None, iterationsCount=self.s.ransac_iters,
            reprojectionError=px, confidence=0.999, flags=self._flag if guess is None else
            cv2.SOLVEPNP_ITERATIVE, **kw)
        if not ok or inl is None or len(inl) < 4:
            return None
        inl = inl.reshape(-1)
        rvec, tvec = cv2.solvePnPRefineLM(obj_pts[inl].astype(np.float64), img_pts[inl].astype(np.float64), self.K,
                                          None, rvec, tvec)
        T = _pose(rvec, tvec)
        err = np.linalg.norm(project(self.K, T, obj_pts) - img_pts, axis=1)
        tight = np.nonzero(err < 0.5 * px)[0]
        if guess is None and len(tight) >= 6:
            # LM again on the matches within half the threshold: at the full one, poses millimetres apart keep
            # the same inliers, and a minimal sample's pose may be either
            rvec, tvec = cv2.solvePnPRefineLM(obj_pts[tight].astype(np.float64), img_pts[tight].astype(np.float64),
                                              self.K, None, rvec, tvec)
            T = _pose(rvec, tvec)
            err = np.linalg.norm(project(self.K, T, obj_pts) - img_pts, axis=1)
        return T, np.nonzero(err < px)[0]

    def _lm(self, obj_pts: np.ndarray, img_pts: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Levenberg-Marquardt from ``T`` with shrinking inlier thresholds: the refinement's matches are already
        gated by position, so the few outliers are trimmed by residual (RANSAC's minimal samples would only let
        the pose jump)."""
        import cv2

        rvec, tvec = _rt(T)
        idx = np.arange(len(obj_pts))
        for thr in (2.0 * self.s.refine_px, 1.5 * self.s.refine_px, self.s.refine_px):
            if len(idx) < 6:
                return None
            rvec, tvec = cv2.solvePnPRefineLM(obj_pts[idx].astype(np.float64), img_pts[idx].astype(np.float64),
                                              self.K, None, rvec, tvec)
            T = _pose(rvec, tvec)
            idx = np.nonzero(np.linalg.norm(project(self.K, T, obj_pts) - img_pts, axis=1) < thr)[0]
        return T, idx

    def _plausible(self, obj_id: int, T: np.ndarray, uv_inl: np.ndarray) -> bool:
        z = T[2, 3]
        if not (0.05 < z < 5.0) or len(uv_inl) < self.s.min_inliers:
            return False
        if float(np.sqrt(uv_inl.var(axis=0).sum())) < self.s.min_spread_px:
            return False
        c = project(self.K, T, np.zeros((1, 3)))[0]
        # the model's projected size must agree with the inliers' spread (a far-off depth is a degenerate fit)
        size_px = self.K[0, 0] * self.diameter[obj_id] / z
        spread = float(np.ptp(uv_inl, axis=0).max())
        margin = size_px
        return (-margin < c[0] < self.width + margin and -margin < c[1] < self.height + margin
                and spread < 1.5 * size_px)

    # ---- refinement -----------------------------------------------------------------------------------------
    def _window(self, obj_id: int, T: np.ndarray) -> tuple[int, int, int, int] | None:
        """The image window the object's render crop lies in (its projected box plus the crop's pad and a
        margin), or None when it is off the image or reaches behind the camera's near side."""
        p = self.box_pts[obj_id] @ T[:3, :3].T + T[:3, 3]
        if np.any(p[:, 2] < 0.02):
            return (0, 0, self.width, self.height) if np.any(p[:, 2] > 0) else None
        uv = project(self.K, T, self.box_pts[obj_id])
        pad = 8 + 2
        u0, v0 = max(int(np.floor(uv[:, 0].min())) - pad, 0), max(int(np.floor(uv[:, 1].min())) - pad, 0)
        u1 = min(int(np.ceil(uv[:, 0].max())) + pad + 1, self.width)
        v1 = min(int(np.ceil(uv[:, 1].max())) + pad + 1, self.height)
        return None if u1 <= u0 or v1 <= v0 else (u0, v0, u1 - u0, v1 - v0)

    def _refine(self, obj_id: int, T: np.ndarray, uv: np.ndarray, desc: np.ndarray, inliers: int
                ) -> tuple[np.ndarray, int]:
        """Render-and-compare on features: match the render's features at the current pose to the image's nearby
        ones, re-solve the pose; stops when the support drops."""
        import cv2

        best_T, best_n = T, inliers
        for _ in range(self.s.refine_iters):
            win = self._window(obj_id, best_T)
            crop = None if win is None else crop_to_object(*self.scene.render(obj_id, best_T, win))
            if crop is None:
                break
            crop = (crop[0], crop[1], (crop[2][0] + win[0], crop[2][1] + win[1]))
            ruv, rdesc, rpts = features_with_points(self.render_sift, crop[0], crop[1], self.K, best_T, crop[2])
            if len(ruv) < 6:
                break
            (u0, v0), (h, w) = crop[2], crop[1].shape
            r = self.s.refine_radius_px
            near = np.nonzero((uv[:, 0] > u0 - r) & (uv[:, 0] < u0 + w + r) & (uv[:, 1] > v0 - r)
                              & (uv[:, 1] < v0 + h + r))[0]
            if len(near) < 6:
                break
            bf = cv2.BFMatcher(cv2.NORM_L2)
            knn = bf.knnMatch(rdesc.astype(np.float32), desc[near].astype(np.float32), k=2)
            ri, qi = [], []
            for i, ms in enumerate(knn):
                if not ms:
                    continue
                m = ms[0]
                if len(ms) > 1 and m.distance >= self.s.refine_ratio * ms[1].distance:
                    continue
                if np.linalg.norm(uv[near[m.trainIdx]] - ruv[i]) <= r:
                    ri.append(i)
                    qi.append(near[m.trainIdx])
            if len(ri) < self.s.min_inliers:
                break
            res = self._lm(rpts[ri], uv[qi], best_T)
            if res is None or len(res[1]) < max(self.s.min_inliers, 0.5 * best_n):
                break
            # a refinement corrects a pose; one that moves it far was led by wrong matches (repeated texture)
            if (np.linalg.norm(res[0][:3, 3] - T[:3, 3]) > self.s.refine_max_move * self.diameter[obj_id]
                    or np.degrees(relative_rotation_angle(res[0][:3, :3], T[:3, :3])) > self.s.refine_max_deg):
                break
            best_T, best_n = res[0], len(res[1])
            # refinement only where needed: with this support the pose is already what another round gives
            if self.s.refine_enough and best_n >= self.s.refine_enough:
                break
        return best_T, best_n

    # ---- one frame ------------------------------------------------------------------------------------------
    def estimate(self, rgb: np.ndarray) -> list[FrameEstimate]:
        """Detections in one RGB image (H, W, 3 uint8), best score first."""
        import cv2

        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        f = self.s.upscale
        if f != 1.0:
            gray = cv2.resize(gray, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)
        kps, desc = self.sift.detectAndCompute(gray, None)
        if desc is None or len(kps) < self.s.min_matches:
            return []
        # pixel centres: (u + 0.5) / f - 0.5 maps the resized image's coordinates back to the frame's
        uv = (np.array([k.pt for k in kps], dtype=np.float64) + 0.5) / f - 0.5
        out: list[FrameEstimate] = []
        for obj_id, (qi, ti) in sorted(self._matches(desc).items()):
            qi, ti = qi.copy(), ti.copy()
            for _ in range(self.s.max_instances):
                if len(qi) < self.s.min_matches:
                    break
                res = self._pnp(self.tpl.pts[ti], uv[qi], self.s.ransac_px)
                if res is None:
                    break
                T, inl = res
                if not self._plausible(obj_id, T, uv[qi[inl]]):
                    break
                n = len(inl)
                if self.scene is not None:
                    T, n = self._refine(obj_id, T, uv, desc, n)
                if n >= self.s.min_verified:
                    out.append(FrameEstimate(obj_id, T, float(1.0 - np.exp(-n / self.s.score_scale)), n))
                # drop this instance's inliers and every match inside its silhouette, then look for another
                keep = np.ones(len(qi), bool)
                keep[inl] = False
                hull = cv2.convexHull(project(self.K, T, self.hull[obj_id]).astype(np.float32))
                for j in np.nonzero(keep)[0]:
                    if cv2.pointPolygonTest(hull, (float(uv[qi[j], 0]), float(uv[qi[j], 1])), False) >= 0:
                        keep[j] = False
                qi, ti = qi[keep], ti[keep]
        out = self._suppress(out)
        self._visibility(out)
        return out

    def _suppress(self, ests: list[FrameEstimate]) -> list[FrameEstimate]:
        """Two estimates (of any objects) whose centres nearly coincide are one object: keep the better."""
        ests = sorted(ests, key=lambda e: (-e.score, e.obj_id))
        kept: list[FrameEstimate] = []
        for e in ests:
            if all(np.linalg.norm(e.T_co[:3, 3] - k.T_co[:3, 3])
                   >= self.s.duplicate_frac * min(self.diameter[e.obj_id], self.diameter[k.obj_id]) for k in kept):
                kept.append(e)
        return kept

    def _visibility(self, ests: list[FrameEstimate]) -> None:
        """Each estimate's visible pixels and box: its projected hull minus the hulls of nearer estimates."""
        import cv2

        if not ests:
            return
        label = np.full((self.height, self.width), -1, np.int32)
        for i in sorted(range(len(ests)), key=lambda i: -ests[i].T_co[2, 3]):  # far to near: near ones win
            e = ests[i]
            uvh = project(self.K, e.T_co, self.hull[e.obj_id])
            hull = cv2.convexHull(np.clip(uvh, -1e4, 1e4).astype(np.int32))
            cv2.fillConvexPoly(label, hull, i)
        for i, e in enumerate(ests):
            vs, us = np.nonzero(label == i)
            e.n_px = float(len(us))
            if len(us):
                e.bbox = (int(us.min()), int(vs.min()), int(us.max() - us.min() + 1), int(vs.max() - vs.min() + 1))
