"""Depth geometry for the RGB-D method: back-projection of a depth image, its surface normals, surface samples of
a model, and point-to-plane ICP of model points against observed points (scipy's cKDTree; no other dependency).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def point_map(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points (H, W, 3) m of a depth image (m); (0, 0, 0) where the depth is 0."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = np.asarray(depth, np.float64)
    return np.dstack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z])


def normal_map(pts: np.ndarray, step: int = 2) -> np.ndarray:
    """Unit normals (H, W, 3) of a point map, facing the camera, from central differences ``step`` pixels apart;
    (0, 0, 0) where a neighbour is missing or lies across a depth edge."""
    p = pts
    s = step
    dx = np.zeros_like(p)
    dy = np.zeros_like(p)
    dx[:, s:-s] = p[:, 2 * s:] - p[:, :-2 * s]
    dy[s:-s] = p[2 * s:] - p[:-2 * s]
    n = np.cross(dx, dy)
    norm = np.linalg.norm(n, axis=2, keepdims=True)
    z = p[..., 2]
    ok = (z > 0) & (norm[..., 0] > 0)
    # a neighbour across a depth edge gives a normal of neither surface
    for d in (dx, dy):
        ok &= np.abs(d[..., 2]) < 0.05 * np.maximum(z, 1e-6) * s
    n = np.where(ok[..., None], n / np.maximum(norm, 1e-12), 0.0)
    flip = np.sum(n * p, axis=2) > 0  # normals point towards the camera (at the origin)
    n[flip] *= -1.0
    return n


@dataclass(frozen=True)
class SurfaceSamples:
    """Points (n, 3) m on a model's surface (area-uniform, seeded), their face normals (n, 3) and texture
    colours (n, 3) uint8."""

    pts: np.ndarray
    normals: np.ndarray
    colors: np.ndarray


def sample_surface(model, n: int = 1500, seed: int = 0) -> SurfaceSamples:
    """Area-uniform samples of a model's triangles with their face normals and colours (texture at the
    interpolated uv; the model's fallback colour where it has no texture)."""
    rng = np.random.default_rng(seed)
    v = np.asarray(model.vertices, np.float64)
    f = np.asarray(model.faces, np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    area = np.linalg.norm(cr, axis=1)
    fi = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s1 = np.sqrt(r1)
    w = np.column_stack([1 - s1, s1 * (1 - r2), s1 * r2])
    pts = w[:, :1] * a[fi] + w[:, 1:2] * b[fi] + w[:, 2:] * c[fi]
    nrm = cr[fi] / np.maximum(area[fi, None], 1e-12)
    if model.uv is not None and model.texture is not None:
        uv = np.asarray(model.uv, np.float64)
        t = w[:, :1] * uv[f[fi, 0]] + w[:, 1:2] * uv[f[fi, 1]] + w[:, 2:] * uv[f[fi, 2]]
        th, tw = model.texture.shape[:2]
        x = np.clip((t[:, 0] % 1.0) * (tw - 1), 0, tw - 1).astype(int)
        y = np.clip((1.0 - t[:, 1] % 1.0) * (th - 1), 0, th - 1).astype(int)
        col = np.asarray(model.texture)[y, x, :3]
    else:
        col = np.tile((np.asarray(model.rgba[:3]) * 255).astype(np.uint8), (n, 1))
    return SurfaceSamples(pts, nrm, np.asarray(col, np.uint8))


def _exp_se3(x: np.ndarray) -> np.ndarray:
    """4x4 transform of a small twist ``(rx, ry, rz, tx, ty, tz)`` (rotation by Rodrigues' formula)."""
    w, t = x[:3], x[3:]
    th = float(np.linalg.norm(w))
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        R = np.eye(3) + W
    else:
        R = np.eye(3) + np.sin(th) / th * W + (1 - np.cos(th)) / th ** 2 * (W @ W)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


@dataclass(frozen=True)
class IcpResult:
    T: np.ndarray  # refined pose (model -> camera)
    rmse: float  # point-to-plane residual of the inliers, m
    inlier_frac: float  # share of the source points with a target within the last gate
    inliers: int


def icp_point_to_plane(src: np.ndarray, T: np.ndarray, tree, tgt: np.ndarray, tgt_n: np.ndarray,
                       gates: tuple[float, ...] = (0.03, 0.015, 0.008, 0.005, 0.004, 0.004)) -> IcpResult:
    """Point-to-plane ICP: model points ``src`` (n, 3, model frame) at pose ``T`` against observed camera-frame
    points ``tgt`` (with ``tree``, their cKDTree, and unit normals ``tgt_n``). One Gauss-Newton step per gate
    (m): correspondences farther than the gate are left out, so the gates shrink from the expected initial
    error to the sensor's noise."""
    T = np.array(T, np.float64)
    inl = np.zeros(0, bool)
    r = np.zeros(0)
    for gate in gates:
        p = src @ T[:3, :3].T + T[:3, 3]
        d, j = tree.query(p, distance_upper_bound=gate)
        inl = np.isfinite(d)
        if inl.sum() < 6:
            return IcpResult(T, float("inf"), float(inl.mean()) if len(inl) else 0.0, int(inl.sum()))
        pi, q, n = p[inl], tgt[j[inl]], tgt_n[j[inl]]
        # rotation about the points' centroid, not the camera: damping and step caps then act on the object's
        # turn alone (about the camera, a small turn is also a large shift)
        c = pi.mean(axis=0)
        A = np.hstack([np.cross(pi - c, n), n])
        b = np.sum((q - pi) * n, axis=1)
        H = A.T @ A
        # damped: a can or a flat face leaves directions unconstrained (turning about the axis, sliding in the
        # plane), where an undamped step is arbitrary; those stay where the initial pose put them
        H += np.diag(1e-3 * np.maximum(np.diag(H), 1e-9 * len(b))) + 1e-3 * np.trace(H) / 6 * np.eye(6)
        x = np.linalg.solve(H, A.T @ b)
        x[:3] *= min(1.0, 0.3 / max(float(np.linalg.norm(x[:3])), 1e-12))
        x[3:] *= min(1.0, gate / max(float(np.linalg.norm(x[3:])), 1e-12))
        D = _exp_se3(x)
        D[:3, 3] += c - D[:3, :3] @ c
        T = D @ T
        r = b - A @ x  # the point-to-plane residual (what rmse reports)
    rmse = float(np.sqrt(np.mean(r ** 2))) if len(r) else float("inf")
    return IcpResult(T, rmse, float(inl.mean()), int(inl.sum()))
