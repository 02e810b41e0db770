"""Depth-based pose hypotheses of the RGB-D method: which model, at which pose, explains one depth segment that no
estimate explains.

1. Models: those not found yet whose size fits the segment, ranked by colour (hue-saturation histogram of the
   segment's pixels against the model's texture samples); the best few are tried.
2. Orientations: a fixed set (view directions x in-plane turns), each placed with its camera-facing surface's
   centroid on the segment's centroid and scored by a projective look-up of the model's surface samples: depth
   difference (capped) and colour difference at their pixels.
3. The best few are refined by point-to-plane ICP against the segment's points. Shape leaves the symmetric
   alternatives open (a can upside down or turned about its axis, a box turned over): each refined pose is
   expanded into the 24 turns of the model's principal-axis frame, which the texture tells apart (normalised
   cross-correlation of the samples' grey values with the image's); the best are refined again.
4. The winner per model is rendered and checked against the observed depth (the estimator's check); across models
   the best fit (depth support x share of the segment covered x texture agreement) is kept.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import permutations, product
from typing import Any

import numpy as np

from poseestimate.icp import SurfaceSamples, icp_point_to_plane, sample_surface
from poseestimate.rgb import FrameEstimate
from poseestimate.templates import look_at_T_co, sphere_directions

_CAP_M = 0.03  # depth differences are capped here (an occluded or missing sample costs as much as a far one)
_GATES = (0.04, 0.03, 0.02, 0.012, 0.008, 0.005, 0.004)


def orientation_set(n_dir: int, n_roll: int) -> np.ndarray:
    """(n_dir * n_roll, 3, 3) object orientations in the camera: Fibonacci view directions x in-plane turns."""
    out = []
    for d in sphere_directions(n_dir):
        R0 = look_at_T_co(d, 1.0)[:3, :3]
        for k in range(n_roll):
            a = 2 * np.pi * k / n_roll
            c, s = np.cos(a), np.sin(a)
            out.append(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ R0)
    return np.array(out)


def cube_group() -> np.ndarray:
    """The 24 rotations that map the coordinate axes onto themselves (signed permutations, det +1)."""
    out = []
    for perm in permutations(range(3)):
        for signs in product((1, -1), repeat=3):
            M = np.zeros((3, 3))
            for i, j in enumerate(perm):
                M[i, j] = signs[i]
            if np.linalg.det(M) > 0:
                out.append(M)
    return np.array(out)


def hs_hist(rgb_px: np.ndarray) -> np.ndarray:
    """Normalised hue-saturation histogram (8 x 4) of (n, 3) uint8 RGB pixels; value-only pixels (grey, white,
    black) in 2 more bins, so labels and lids count too."""
    import cv2

    hsv = cv2.cvtColor(rgb_px.reshape(-1, 1, 3).astype(np.uint8), cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(int)
    grey = hsv[:, 1] < 50
    h = np.zeros(34)
    hb = np.minimum(hsv[~grey, 0] * 8 // 180, 7) * 4 + np.minimum((hsv[~grey, 1] - 50) * 4 // 206, 3)
    np.add.at(h, hb, 1)
    h[32] = np.sum(grey & (hsv[:, 2] < 128))
    h[33] = np.sum(grey & (hsv[:, 2] >= 128))
    return h / max(h.sum(), 1)


class HypothesisSearch:
    """Model surface samples, colour histograms, principal-axis frames and the orientation set (built once)."""

    def __init__(self, models: dict[int, Any], K: np.ndarray, width: int, height: int, settings: Any) -> None:
        self.s = settings
        self.K = np.asarray(K, float)
        self.width, self.height = int(width), int(height)
        self.diameter = {oid: float(m.diameter) for oid, m in models.items()}
        self.samples: dict[int, SurfaceSamples] = {oid: sample_surface(m, 1500, seed=oid) for oid, m in models.items()}
        self.hist = {oid: hs_hist(s.colors) for oid, s in self.samples.items()}
        self.rot = orientation_set(settings.hyp_directions, settings.hyp_rolls)
        self.group = cube_group()
        self.frame: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for oid, s in self.samples.items():
            c = s.pts.mean(axis=0)
            V = np.linalg.svd(s.pts - c, full_matrices=False)[2].T
            if np.linalg.det(V) < 0:
                V[:, 2] *= -1
            self.frame[oid] = (c, V)
        self._rot_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # ---- projective scores --------------------------------------------------------------------------------
    def _project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        z = np.maximum(p[..., 2], 1e-3)
        u = np.rint(p[..., 0] / z * self.K[0, 0] + self.K[0, 2]).astype(np.int32)
        v = np.rint(p[..., 1] / z * self.K[1, 1] + self.K[1, 2]).astype(np.int32)
        inside = (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        return np.clip(u, 0, self.width - 1), np.clip(v, 0, self.height - 1), z, inside

    def _coarse_cost(self, pc: np.ndarray, nc: np.ndarray, col: np.ndarray, t: np.ndarray, view: np.ndarray,
                     depth: np.ndarray, rgb: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """Cost per pose (k) of camera-frame samples ``pc + t`` (k, n, 3): over the camera-facing ones, the
        projected depth difference (capped, also where the pixel is off the segment) plus the colour difference."""
        facing = nc @ view.astype(np.float32) < 0
        u, v, z, inside = self._project(pc + t[:, None, :].astype(np.float32))
        on = inside & seg[v, u]
        dz = np.where(on, np.minimum(np.abs(depth[v, u] - z), _CAP_M), _CAP_M) / _CAP_M
        dcol = np.abs(rgb[v, u].astype(np.float32) - col[None]).mean(axis=2) / 255.0
        cost = dz + np.where(on, dcol, 1.0)
        return np.sum(cost * facing, axis=1) / np.maximum(facing.sum(axis=1), 1)

    def _texture_cost(self, oid: int, Ts: np.ndarray, depth: np.ndarray, grey: np.ndarray, seg: np.ndarray
                      ) -> np.ndarray:
        """Cost per pose (k, 4, 4), all surface samples: capped depth difference of the camera-facing ones plus
        (1 - NCC) / 2 of their texture grey against the image grey where they land on the segment."""
        s = self.samples[oid]
        Rt = Ts[:, :3, :3].transpose(0, 2, 1)
        p = s.pts[::2] @ Rt + Ts[:, None, :3, 3]  # (k, n, 3) by batched matmul (einsum is several times slower)
        n = s.normals[::2] @ Rt
        facing = np.sum(n * p, axis=2) < 0
        u, v, z, inside = self._project(p)
        obs = depth[v, u]
        # against the whole depth image: a sample hidden by a nearer surface is neutral, one where the depth sees
        # a farther surface (or nothing) costs the cap, as a sample off the object would
        hidden = inside & (obs > 0) & (obs < z - _CAP_M)
        dz = np.where(inside & (obs > 0), np.minimum(np.abs(obs - z), _CAP_M), _CAP_M) / _CAP_M
        dz = np.where(hidden, 0.5, dz)
        cnt = np.maximum(facing.sum(axis=1), 1)
        geo = np.sum(dz * facing, axis=1) / cnt
        on = inside & facing & (np.abs(obs - z) < 0.01)
        a = np.broadcast_to(s.colors[::2].astype(np.float32).mean(axis=1), on.shape)
        b = grey[v, u]
        w = on.astype(np.float32)
        m = np.maximum(w.sum(axis=1), 1)[:, None]
        a = a - (a * w).sum(axis=1, keepdims=True) / m
        b = b - (b * w).sum(axis=1, keepdims=True) / m
        ncc = (a * b * w).sum(axis=1) / np.sqrt(np.maximum((a * a * w).sum(axis=1) * (b * b * w).sum(axis=1), 1e-9))
        return geo + (1.0 - ncc) / 2.0

    # ---- the steps ------------------------------------------------------------------------------------------
    def _rotated(self, oid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The model's coarse samples (every 10th) turned by every orientation of the set: points and normals
        (k, n, 3) float32 and colours (n, 3), computed once per model."""
        if oid not in self._rot_cache:
            s = self.samples[oid]
            sub = np.arange(0, len(s.pts), 10)
            Rt = self.rot.astype(np.float32).transpose(0, 2, 1)
            self._rot_cache[oid] = (s.pts[sub].astype(np.float32) @ Rt, s.normals[sub].astype(np.float32) @ Rt,
                                    s.colors[sub].astype(np.float32))
        return self._rot_cache[oid]

    def _coarse(self, oid: int, c: np.ndarray, depth: np.ndarray, rgb: np.ndarray, seg: np.ndarray
                ) -> list[np.ndarray]:
        """The ``hyp_icp`` best orientations for model ``oid`` at the segment's centroid ``c``."""
        pc, nc, col = self._rotated(oid)
        view = c / np.linalg.norm(c)
        facing = nc @ view.astype(np.float32) < 0
        mean = np.sum(pc * facing[..., None], axis=1) / np.maximum(facing.sum(axis=1), 1)[:, None]
        t = c - mean
        cost = self._coarse_cost(pc, nc, col, t, view, depth, rgb, seg)
        out = []
        for k in np.argsort(cost, kind="stable")[:self.s.hyp_icp]:
            T = np.eye(4)
            T[:3, :3] = self.rot[k]
            # the visible part of the segment is not the model's whole camera-facing side: slide along the
            # viewing ray until the samples' median depth matches the observed one
            u, v, z, inside = self._project(pc[k] + t[k])
            ok = facing[k] & inside & seg[v, u]
            shift = float(np.median(depth[v[ok], u[ok]] - z[ok])) if ok.sum() >= 5 else 0.0
            T[:3, 3] = t[k] + view * shift / max(float(view[2]), 1e-3)
            out.append(T)
        return out

    def _camera_facing(self, oid: int, T: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """The surface samples facing the camera at pose ``T`` that land on the segment (at most
        ``hyp_icp_points``; the objects are near convex, so facing is nearly visible): the others have no
        counterpart among the segment's points and would pull the pose towards wrong ones."""
        s = self.samples[oid]
        ray = s.pts @ T[:3, :3].T + T[:3, 3]
        u, v, _, inside = self._project(ray)
        facing = (np.sum((s.normals @ T[:3, :3].T) * ray, axis=1) < 0) & inside & seg[v, u]
        p = s.pts[facing]
        return p[::max(1, len(p) // self.s.hyp_icp_points)]

    def _variants(self, oid: int, T: np.ndarray) -> np.ndarray:
        """``T`` turned by the 24 rotations of the model's principal-axis frame about the samples' centroid."""
        c, V = self.frame[oid]
        out = np.tile(T, (len(self.group), 1, 1))
        for i, G in enumerate(self.group):
            Rg = V @ G @ V.T  # model frame: x -> c + Rg (x - c)
            out[i, :3, :3] = T[:3, :3] @ Rg
            out[i, :3, 3] = T[:3, :3] @ (c - Rg @ c) + T[:3, 3]
        return out

    def _icp(self, oid: int, T: np.ndarray, tree, q: np.ndarray, qn: np.ndarray, seg: np.ndarray
             ) -> np.ndarray | None:
        src = self._camera_facing(oid, T, seg)
        if len(src) < 10:
            return None
        r = icp_point_to_plane(src, T, tree, q, qn, gates=_GATES)
        return r.T if np.isfinite(r.rmse) else None

    def _search_model(self, oid: int, c: np.ndarray, tree, q: np.ndarray, qn: np.ndarray, depth: np.ndarray,
                      rgb: np.ndarray, grey: np.ndarray, seg: np.ndarray) -> tuple[float, np.ndarray] | None:
        """The best pose of model ``oid`` for the segment and its texture cost."""
        cands = []
        for T in self._coarse(oid, c, depth, rgb, seg):
            T1 = self._icp(oid, T, tree, q, qn, seg)
            if T1 is not None:
                cands.append(self._variants(oid, T1))
        if not cands:
            return None
        Ts = np.concatenate(cands)
        cost = self._texture_cost(oid, Ts, depth, grey, seg)
        best = None
        for k in np.argsort(cost, kind="stable")[:self.s.hyp_render]:
            T2 = self._icp(oid, Ts[k], tree, q, qn, seg)
            if T2 is None:
                continue
            c2 = float(self._texture_cost(oid, T2[None], depth, grey, seg)[0])
            if best is None or c2 < best[0]:
                best = (c2, T2)
        return best

    def best(self, rgb: np.ndarray, depth: np.ndarray, P: np.ndarray, N: np.ndarray, seg: np.ndarray,
             found: set[int], render: Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray]],
             check: Callable[[np.ndarray, np.ndarray], float | None]) -> FrameEstimate | None:
        """The best model and pose for one unexplained segment (``seg``, a pixel mask of the point map ``P`` with
        normals ``N``), or None; ``render(obj_id, T)`` gives (RGB, depth), ``check(render depth, depth)`` the
        depth support or None."""
        from scipy.spatial import cKDTree

        q, qn, qc = P[seg], N[seg], rgb[seg]
        ext = float(np.linalg.norm(np.percentile(q, 98, axis=0) - np.percentile(q, 2, axis=0)))
        cands = [oid for oid in self.samples if oid not in found and ext < 1.2 * self.diameter[oid]]
        if not cands:
            return None
        hq = hs_hist(qc)
        sim = {o: float(np.sum(np.sqrt(hq * self.hist[o]))) for o in cands}
        cands.sort(key=lambda o: (-sim[o], o))
        tree = cKDTree(q)
        c = q.mean(axis=0)
        grey = rgb.astype(np.float32).mean(axis=2)
        best: tuple[float, int, np.ndarray, float] | None = None
        for oid in cands[:self.s.hyp_models]:
            if sim[oid] < self.s.hyp_sim_frac * sim[cands[0]]:  # a far worse colour match is not worth a search
                break
            res = self._search_model(oid, c, tree, q, qn, depth, rgb, grey, seg)
            if res is None:
                continue
            tex, T = res
            ren = render(oid, T)[1]
            support = check(ren, depth)
            cover = float(np.mean(ren[seg] > 0))
            if support is None or cover < self.s.min_cover:
                continue
            fit = support * cover * sim[oid] * max(1.0 - tex, 0.0)
            if best is None or fit > best[0]:
                best = (fit, oid, T, support)
        if best is None or best[0] < self.s.min_fit:
            return None
        return FrameEstimate(best[1], best[2], float(self.s.hyp_score * best[0]), 0)
