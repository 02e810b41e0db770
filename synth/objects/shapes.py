"""Deterministic triangle meshes for the HOPE stand-ins, in the BOP model frame.

Every builder returns ``(vertices, faces, uv)``: vertices (N, 3) float64 in metres with the origin at the
bounding-box centre and +Z up (the bbox equals the catalog size exactly), faces (M, 3) int64 wound
counter-clockwise seen from outside (outward normals), uv (N, 2) in [0, 1] with v up (v = 0 is the bottom
row of the texture image, the OBJ / PLY convention; MuJoCo's ``usertexcoord`` wants ``1 - v``).

Texture atlases (``TEX_SIZE`` square):

- boxes and cartons: one cell per face direction (``BOX_CELLS``); the front is the -y face, the back +y.
  ``BOX_FACE_AXES`` gives, per face, the model axes that run along the texture's u (right) and v (up) as a
  viewer facing that face sees it, so printed text reads correctly.
- solids of revolution: the side band wraps once around (u from 0 to 1, increasing counter-clockwise seen
  from above, u = 0.25 facing -y, the seam at -x) and runs bottom to top along the profile's arc length;
  the top and bottom caps get their own square cells (``REV_CELLS``).

Vertices are duplicated at the UV seam and along sharp edges, so the meshes are closed (watertight once
coincident vertices are merged) but not index-connected there; ``vertex_normals`` smooths across the seam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from poserender.catalog import HopeObject

TEX_SIZE = 512
_INSET = 1.5 / TEX_SIZE  # keep UVs 1.5 texels inside their cell so bilinear filtering does not bleed
GRID_STEP = 0.01  # max spacing (m) of the vertex grid on flat faces and along profiles
N_THETA = 64  # segments around solids of revolution (a multiple of 4: the bbox is hit exactly)

# (u0, v0, u1, v1) with v up.
BOX_CELLS: dict[str, tuple[float, float, float, float]] = {
    "-y": (0.0, 0.375, 0.5, 1.0),  # front
    "+y": (0.5, 0.375, 1.0, 1.0),  # back
    "+x": (0.0, 0.0, 0.25, 0.375),
    "-x": (0.25, 0.0, 0.5, 0.375),
    "+z": (0.5, 0.0, 0.75, 0.375),  # top
    "-z": (0.75, 0.0, 1.0, 0.375),  # bottom
}
# face -> (u axis, u sign, v axis, v sign): the model axes along the texture's right and up directions.
BOX_FACE_AXES: dict[str, tuple[int, int, int, int]] = {
    "-y": (0, +1, 2, +1),
    "+y": (0, -1, 2, +1),
    "+x": (1, +1, 2, +1),
    "-x": (1, -1, 2, +1),
    "+z": (0, +1, 1, +1),
    "-z": (0, -1, 1, +1),
}
REV_CELLS: dict[str, tuple[float, float, float, float]] = {
    "side": (0.0, 0.3125, 1.0, 1.0),
    "top": (0.0, 0.0, 0.3125, 0.3125),
    "bottom": (0.3125, 0.0, 0.625, 0.3125),
}

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray]


def cell_pixels(
    cell: tuple[float, float, float, float], tex_size: int = TEX_SIZE
) -> tuple[int, int, int, int]:
    """Pixel box ``(col0, row0, col1, row1)`` (row 0 at the image top, exclusive ends) of a UV cell."""
    u0, v0, u1, v1 = cell
    return (
        round(u0 * tex_size),
        round((1.0 - v1) * tex_size),
        round(u1 * tex_size),
        round((1.0 - v0) * tex_size),
    )


def _to_cell(
    local_uv: np.ndarray, cell: tuple[float, float, float, float], inset_u: bool = True
) -> np.ndarray:
    """Map face-local UVs in [0, 1]^2 into an atlas cell, inset by ``_INSET``."""
    u0, v0, u1, v1 = cell
    iu = _INSET if inset_u else 0.0
    u = (u0 + iu) + local_uv[:, 0] * ((u1 - iu) - (u0 + iu))
    v = (v0 + _INSET) + local_uv[:, 1] * ((v1 - _INSET) - (v0 + _INSET))
    return np.stack([u, v], axis=1)


class _Builder:
    """Accumulates vertices, UVs and triangles of a mesh."""

    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.uvs: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.n = 0

    def add(self, verts: np.ndarray, uv: np.ndarray, faces: np.ndarray) -> None:
        self.verts.append(np.asarray(verts, dtype=np.float64))
        self.uvs.append(np.asarray(uv, dtype=np.float64))
        self.faces.append(np.asarray(faces, dtype=np.int64) + self.n)
        self.n += len(verts)

    def result(self) -> Mesh:
        V = np.concatenate(self.verts)
        UV = np.clip(np.concatenate(self.uvs), 0.0, 1.0)
        F = np.concatenate(self.faces).reshape(-1, 3)
        return V, F, UV


def _divisions(length: float) -> int:
    return max(1, math.ceil(length / GRID_STEP - 1e-9))


def _planar_face(
    b: _Builder, points: np.ndarray, face: str, size: np.ndarray, nu: int | None = None, nv: int | None = None
) -> None:
    """Add a convex planar quad lying on the side ``face`` of the bbox, UV-projected into its cell.

    The quad is split into a grid of at most ``GRID_STEP`` spacing (or ``nu`` x ``nv`` cells along the
    face's u and v) so that vertices sample the surface roughly uniformly; neighbouring quads must split
    their shared edges alike so that the mesh stays closed.
    """
    ua, us, va, vs = BOX_FACE_AXES[face]
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) != 4:
        raise ValueError("planar faces are quads")
    local = np.stack([us * pts[:, ua], vs * pts[:, va]], axis=1)
    centre = local.mean(axis=0)
    order = np.argsort(np.arctan2(local[:, 1] - centre[1], local[:, 0] - centre[0]), kind="stable")
    p0, p1, p2, p3 = pts[order]
    if nu is None:
        nu = _divisions(max(np.linalg.norm(p1 - p0), np.linalg.norm(p2 - p3)))
    if nv is None:
        nv = _divisions(max(np.linalg.norm(p3 - p0), np.linalg.norm(p2 - p1)))
    a = (np.arange(nu + 1) / nu)[None, :, None]
    c = (np.arange(nv + 1) / nv)[:, None, None]
    grid = (1 - c) * ((1 - a) * p0 + a * p1) + c * ((1 - a) * p3 + a * p2)
    V = grid.reshape(-1, 3)
    for i in range(3):  # corners and edges exactly on the bbox planes they started on
        for p in (p0, p1, p2, p3):
            V[np.abs(V[:, i] - p[i]) < 1e-12, i] = p[i]
    luv = np.stack([0.5 + us * V[:, ua] / size[ua], 0.5 + vs * V[:, va] / size[va]], axis=1)
    w = nu + 1
    ii, jj = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    q = (ii * w + jj).ravel()
    F = np.concatenate([np.stack([q, q + 1, q + w + 1], 1), np.stack([q, q + w + 1, q + w], 1)])
    b.add(V, _to_cell(luv, BOX_CELLS[face]), F)


def box_mesh(size: tuple[float, float, float]) -> Mesh:
    """A rectangular box with the given size (m), 24 vertices (one quad per face, flat normals)."""
    s = np.asarray(size, dtype=np.float64)
    h = 0.5 * s
    b = _Builder()
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * h
    for face in ("-y", "+y", "+x", "-x", "+z", "-z"):
        axis = "xyz".index(face[1])
        sign = 1.0 if face[0] == "+" else -1.0
        quad = corners[np.sign(corners[:, axis]) == sign]
        _planar_face(b, quad, face, s)
    return b.result()


def carton_levels(size: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """Carton heights in the model frame (m): top of the walls, bottom of the fin, top; and fin thickness."""
    _, Y, H = (float(v) for v in size)
    fin_h, fin_t, roof_h = 0.06 * H, min(0.004, 0.08 * Y), 0.26 * Y
    zt = 0.5 * H
    zr_top = zt - fin_h  # where the roof slopes meet the fin
    zb = zr_top - roof_h * (1.0 - fin_t / Y)  # top of the vertical walls
    return zb, zr_top, zt, fin_t


def carton_mesh(size: tuple[float, float, float]) -> Mesh:
    """A gable-top carton: a box body, two roof slopes meeting at a ridge along x, and a thin fin on top.

    The cross-section in the y-z plane is extruded along x; the roof panels continue the +-y faces'
    label cells (the printed front runs up the gable as on real cartons), the ends use the +-x cells.
    """
    s = np.asarray(size, dtype=np.float64)
    X, Y, H = s
    zb, zr_top, zt, fin_t = carton_levels(size)
    y2, t2, x2 = 0.5 * Y, 0.5 * fin_t, 0.5 * X
    # cross-section polygon (y, z), counter-clockwise seen from +x (y right, z up)
    sec = np.array(
        [[-y2, -zt], [y2, -zt], [y2, zb], [t2, zr_top], [t2, zt], [-t2, zt], [-t2, zr_top], [-y2, zb]]
    )
    side_face = ["-z", "+y", "+y", "+y", "+z", "-y", "-y", "-y"]
    n_y = _divisions(Y)  # every edge across y (bottom, fin top, the end pieces' joints) splits alike
    b = _Builder()
    for i in range(len(sec)):
        p, q = sec[i], sec[(i + 1) % len(sec)]
        quad = np.array([[-x2, p[0], p[1]], [x2, p[0], p[1]], [x2, q[0], q[1]], [-x2, q[0], q[1]]])
        _planar_face(b, quad, side_face[i], s, nv=n_y if side_face[i] in ("+z", "-z") else None)
    pieces = ([0, 1, 2, 7], [7, 2, 3, 6], [6, 3, 4, 5])  # convex parts of the end polygon
    for face, x in (("+x", x2), ("-x", -x2)):
        for idx in pieces:
            pts = np.column_stack([np.full(len(idx), x), sec[idx]])
            _planar_face(b, pts, face, s, nu=n_y)
    return b.result()


@dataclass(frozen=True)
class ProfileSegment:
    """A smooth piece of a revolution profile: points (k, 3) of (rx, ry, z) in metres, z from the bottom."""

    part: str
    points: np.ndarray


def _seg(part: str, pts: list[tuple[float, float, float]]) -> ProfileSegment:
    return ProfileSegment(part, np.asarray(pts, dtype=np.float64))


def _round(part: str, pts: list[tuple[float, float]]) -> ProfileSegment:
    return _seg(part, [(r, r, z) for r, z in pts])


def _can_profile(R: float, H: float, short: bool) -> list[ProfileSegment]:
    mm = 1e-3
    bevel, rim, taper, inset = (
        (0.8 * mm, 1.7 * mm, 0.8 * mm, 0.8 * mm) if short else (1.0 * mm, 2.5 * mm, 1.0 * mm, 1.0 * mm)
    )
    Rb = R - inset
    z1, z2, z3 = bevel, bevel + rim, bevel + rim + taper
    lower = [
        _round("rim", [(R - 1.5 * bevel, 0.0), (R, z1)]),
        _round("rim", [(R, z1), (R, z2)]),
        _round("rim", [(R, z2), (Rb, z3)]),
    ]
    if short:  # two shallow grooves, as on tuna cans
        za, zb_ = z3, H - z3
        g = [za + (zb_ - za) * f for f in (1 / 3, 2 / 3)]
        d, w = 0.6 * mm, 1.0 * mm
        body = _round(
            "body",
            [
                (Rb, za),
                (Rb, g[0] - w),
                (Rb - d, g[0]),
                (Rb, g[0] + w),
                (Rb, g[1] - w),
                (Rb - d, g[1]),
                (Rb, g[1] + w),
                (Rb, zb_),
            ],
        )
    else:
        body = _round("body", [(Rb, z3), (Rb, H - z3)])
    upper = [
        ProfileSegment(s.part, np.column_stack([s.points[::-1, :2], H - s.points[::-1, 2]]))
        for s in reversed(lower)
    ]
    return lower + [body] + upper


def _bottle_profile(ax: float, ay: float, H: float) -> list[ProfileSegment]:
    mm = 1e-3
    rc = 0.75 * ay  # cap radius
    rn = 0.6 * ay  # neck radius
    hc, hn, hs = 0.13 * H, 0.025 * H, 0.2 * H
    zc = H - hc
    zn = zc - hn
    zs = zn - hs
    zbase = 0.02 * H
    t = np.linspace(0.0, 0.5 * math.pi, 10)
    shoulder = [
        (rn + (ax - rn) * math.cos(a), rn + (ay - rn) * math.cos(a), zs + hs * math.sin(a)) for a in t
    ]
    return [
        _seg("body", [(0.9 * ax, 0.9 * ay, 0.0), (0.97 * ax, 0.97 * ay, 0.3 * zbase), (ax, ay, zbase)]),
        _seg("body", [(ax, ay, zbase), (ax, ay, zs)]),
        _seg("shoulder", shoulder),
        _round("neck", [(rn, zn), (rn, zc)]),
        _round("cap", [(rn, zc), (rc, zc)]),
        _round("cap", [(rc, zc), (rc, H - 1.5 * mm)]),
        _round("cap", [(rc, H - 1.5 * mm), (rc - 1.5 * mm, H)]),
    ]


def _shaker_profile(R: float, H: float) -> list[ProfileSegment]:
    mm = 1e-3
    hc = 0.2 * H
    return [
        _round("body", [(R - 2.5 * mm, 0.0), (R - 1.0 * mm, 1.5 * mm)]),
        _round("body", [(R - 1.0 * mm, 1.5 * mm), (R - 1.0 * mm, H - hc)]),
        _round("cap", [(R - 1.0 * mm, H - hc), (R, H - hc)]),
        _round("cap", [(R, H - hc), (R, H - 2.0 * mm)]),
        _round("cap", [(R, H - 2.0 * mm), (R - 2.0 * mm, H)]),
    ]


def _cup_profile(R: float, H: float) -> list[ProfileSegment]:
    mm = 1e-3
    rb, rt = 0.8 * R, 0.94 * R
    return [
        _round("wall", [(rb - 1.0 * mm, 0.0), (rb, 1.5 * mm)]),
        _round("wall", [(rb, 1.5 * mm), (rt, H - 4.0 * mm)]),
        _round("lip", [(rt, H - 4.0 * mm), (R, H - 4.0 * mm)]),
        _round("lip", [(R, H - 4.0 * mm), (R, H - 1.0 * mm)]),
        _round("lip", [(R, H - 1.0 * mm), (R - 1.0 * mm, H)]),
    ]


def revolution_profile(obj: HopeObject) -> list[ProfileSegment]:
    """The profile of a revolution-kind object, bottom to top, as smooth segments (z from 0 to height)."""
    sx, sy, H = obj.size
    if obj.kind in ("can", "short_can"):
        return _can_profile(0.5 * sx, H, obj.kind == "short_can")
    if obj.kind == "bottle":
        return _bottle_profile(0.5 * sx, 0.5 * sy, H)
    if obj.kind == "shaker":
        return _shaker_profile(0.5 * sx, H)
    if obj.kind == "cup":
        return _cup_profile(0.5 * sx, H)
    raise ValueError(f"{obj.name} ({obj.kind}) is not a solid of revolution")


def _arc_lengths(segments: list[ProfileSegment]) -> list[np.ndarray]:
    """Cumulative arc length (m) at every profile point, continuous across segments."""
    out, s0 = [], 0.0
    for seg in segments:
        p = seg.points
        r = 0.5 * (p[:, 0] + p[:, 1])
        d = np.hypot(np.diff(r), np.diff(p[:, 2]))
        out.append(s0 + np.concatenate([[0.0], np.cumsum(d)]))
        s0 = float(out[-1][-1])
    return out


@dataclass(frozen=True)
class SideLayout:
    """Where the parts of a revolution profile fall in the side band.

    ``parts``: (part name, v_lo, v_hi) with band-local v in [0, 1] from the bottom; ``circumference`` and
    ``length`` (m): the band's physical width (perimeter of the widest section) and height (arc length).
    """

    parts: tuple[tuple[str, float, float], ...]
    circumference: float
    length: float


def side_layout(obj: HopeObject) -> SideLayout:
    """The side band layout of a revolution-kind object (for drawing its texture)."""
    segs = revolution_profile(obj)
    arcs = _arc_lengths(segs)
    total = float(arcs[-1][-1])
    parts: list[list] = []
    for seg, s in zip(segs, arcs, strict=True):
        lo, hi = float(s[0]) / total, float(s[-1]) / total
        if parts and parts[-1][0] == seg.part:
            parts[-1][2] = hi
        else:
            parts.append([seg.part, lo, hi])
    a, b = 0.5 * obj.size[0], 0.5 * obj.size[1]
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    return SideLayout(tuple((p, lo, hi) for p, lo, hi in parts), perimeter, total)


def _refine(points: np.ndarray, arc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Insert points linearly so that profile points are at most ``GRID_STEP`` apart (along the arc)."""
    out_p, out_s = [points[:1]], [arc[:1]]
    for i in range(len(points) - 1):
        n = max(1, math.ceil((arc[i + 1] - arc[i]) / GRID_STEP - 1e-9))
        f = (np.arange(1, n + 1) / n)[:, None]
        out_p.append(points[i] + f * (points[i + 1] - points[i]))
        out_s.append(arc[i] + f[:, 0] * (arc[i + 1] - arc[i]))
        out_p[-1][-1], out_s[-1][-1] = points[i + 1], arc[i + 1]
    return np.concatenate(out_p), np.concatenate(out_s)


def revolve(segments: list[ProfileSegment], n_theta: int = N_THETA) -> Mesh:
    """Revolve a profile (bottom to top, z from 0 up) into a closed mesh centred on its bbox.

    Each segment becomes a strip of rings of ``n_theta + 1`` vertices (the seam duplicated: u = 0 and 1);
    the first and last profile points are closed by flat caps mapped into ``REV_CELLS['bottom'/'top']``.
    """
    if n_theta % 4:
        raise ValueError("n_theta must be a multiple of 4 so that the bbox is reached exactly")
    H = float(segments[-1].points[-1, 2])
    u = np.arange(n_theta + 1) / n_theta
    theta = -math.pi + 2.0 * math.pi * u  # u = 0.25 faces -y, seam at -x
    theta[-1] = math.pi
    c, s = np.cos(theta), np.sin(theta)
    for q in range(0, n_theta + 1, n_theta // 4):  # exact axis directions for an exact bbox
        c[q], s[q] = round(c[q]), round(s[q])
    arcs = _arc_lengths(segments)
    total = float(arcs[-1][-1])
    b = _Builder()
    w = n_theta + 1
    for seg, arc in zip(segments, arcs, strict=True):
        p, arc = _refine(seg.points, arc)
        k = len(p)
        X = p[:, 0:1] * c[None, :]
        Y = p[:, 1:2] * s[None, :]
        Z = np.repeat(p[:, 2:3] - 0.5 * H, w, axis=1)
        V = np.stack([X, Y, Z], axis=2).reshape(-1, 3)
        local = np.stack(np.broadcast_arrays(u[None, :], (arc / total)[:, None]), axis=2).reshape(-1, 2)
        UV = _to_cell(local, REV_CELLS["side"], inset_u=False)
        ii, jj = np.meshgrid(np.arange(k - 1), np.arange(n_theta), indexing="ij")
        a = (ii * w + jj).ravel()
        bq, cq, dq = a + 1, a + w + 1, a + w
        F = np.concatenate([np.stack([a, bq, cq], 1), np.stack([a, cq, dq], 1)])
        b.add(V, UV, F)
    for which, p, z_sign in (("bottom", segments[0].points[0], -1.0), ("top", segments[-1].points[-1], 1.0)):
        rx, ry, z = p
        cc, ss = c[:-1], s[:-1]
        ring = np.column_stack([rx * cc, ry * ss, np.full(n_theta, z - 0.5 * H)])
        V = np.vstack([[0.0, 0.0, z - 0.5 * H], ring])
        # seen from outside: top cap u along +x, v along +y; bottom cap (seen from below) u along -x
        lu = 0.5 + 0.5 * (cc if z_sign > 0 else -cc)
        lv = 0.5 + 0.5 * ss
        local = np.vstack([[0.5, 0.5], np.column_stack([lu, lv])])
        UV = _to_cell(local, REV_CELLS[which])
        i = np.arange(n_theta)
        nxt = (i + 1) % n_theta
        F = np.stack([np.zeros(n_theta, np.int64), i + 1, nxt + 1], axis=1)
        if z_sign < 0:
            F = F[:, [0, 2, 1]]
        b.add(V, UV, F)
    return b.result()


def build_mesh(obj: HopeObject) -> Mesh:
    """The stand-in mesh of a HOPE object: ``(vertices m, faces, uv)``; bbox equal to ``obj.size``."""
    if obj.kind == "box":
        return box_mesh(obj.size)
    if obj.kind == "carton":
        return carton_mesh(obj.size)
    return revolve(revolution_profile(obj))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, smooth_angle_deg: float = 30.0) -> np.ndarray:
    """Unit vertex normals (N, 3): area-weighted face normals, smoothed across coincident vertices.

    Vertices that share a position (UV seams, split strips) pool their normals when these differ by less
    than ``smooth_angle_deg``; sharper creases (box edges, rims, caps) stay sharp.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    acc = np.zeros_like(V)
    for k in range(3):
        np.add.at(acc, F[:, k], fn)
    unit = acc / np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-300)
    keys = np.round(V / 1e-9).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    out = unit.copy()
    cos_t = math.cos(math.radians(smooth_angle_deg))
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)])
    for g in np.nonzero(counts > 1)[0]:
        members = order[starts[g] : starts[g + 1]]
        n = unit[members]
        close = (n @ n.T) > cos_t
        pooled = close.astype(np.float64) @ acc[members]
        out[members] = pooled / np.maximum(np.linalg.norm(pooled, axis=1, keepdims=True), 1e-300)
    return out
