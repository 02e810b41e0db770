"""Masks and ``scene_gt_info`` exactly as bop_toolkit defines them (calc_gt_info.py / calc_gt_masks.py):

- ``mask``: the object rendered alone (occlusion ignored), ``dist_gt > 0``;
- ``mask_visib``: bop19 visibility, ``dist_gt > 0 and (dist_gt - dist_scene <= 15 mm or dist_scene == 0)``,
  with distance images (along the ray, not planar depth) and the scene depth as stored in the PNG;
- ``px_count_all``: the alone-silhouette on a canvas 3x the image (so truncated parts count);
- ``px_count_valid``: silhouette pixels with a valid scene depth; ``visib_fract = px_count_visib / px_count_all``;
- boxes ``[x, y, w, h]`` with ``w = max - min`` as bop_toolkit's calc_2d_bbox computes them; both
  ``[-1, -1, -1, -1]`` for an instance with no visible pixel (``bbox_obj`` too, as calc_gt_info.py writes it).

Pixel (u, v) is sampled at its centre's integer coordinates (the project's convention, docs/conventions.md);
bop_toolkit's renderer samples at (u + 0.5, v + 0.5), so its counts differ slightly (docs/formats.md).

The object-alone depth is rendered only inside the object's projected bounding box (an exact crop), never at
full size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from posebop.scene import GtInfo
from poserender.renderer import OffscreenRenderer, Window

VISIB_DELTA = 0.015  # m, bop_toolkit's delta for visibility


@dataclass(frozen=True)
class InstanceGt:
    """Ground truth of one instance in one frame: full-image masks and its gt_info record."""

    mask: np.ndarray
    mask_visib: np.ndarray
    info: GtInfo


def ray_norms(K: np.ndarray, width: int, height: int, u0: int = 0, v0: int = 0) -> np.ndarray:
    """Per-pixel factor that turns planar depth into distance along the ray: ``sqrt(1 + x^2 + y^2)``."""
    u = np.arange(u0, u0 + width, dtype=np.float64)
    v = np.arange(v0, v0 + height, dtype=np.float64)
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    return np.sqrt(1.0 + x[None, :] ** 2 + y[:, None] ** 2)


def _mask_bbox(mask: np.ndarray, u0: int, v0: int) -> tuple[int, int, int, int]:
    """``(x_min, y_min, x_max - x_min, y_max - y_min)`` of the pixels of a non-empty ``mask`` whose corner is pixel
    (u0, v0), from its occupied columns and rows."""
    cols = np.flatnonzero(mask.any(axis=0))
    rows = np.flatnonzero(mask.any(axis=1))
    return int(cols[0]) + u0, int(rows[0]) + v0, int(cols[-1] - cols[0]), int(rows[-1] - rows[0])


def projection_window(vertices_c: np.ndarray, K: np.ndarray, width: int, height: int, pad: int = 2) -> Window | None:
    """The pixel window covering the projected vertices, clipped to bop_toolkit's 3x canvas
    ``[-W, 2W) x [-H, 2H)``; the whole canvas when a vertex is at or behind the camera plane; None when the
    object is entirely behind the camera."""
    z = vertices_c[:, 2]
    if np.all(z <= 1e-6):
        return None
    if np.any(z <= 1e-6):
        return Window(-width, -height, 3 * width, 3 * height)
    u = K[0, 0] * vertices_c[:, 0] / z + K[0, 2]
    v = K[1, 1] * vertices_c[:, 1] / z + K[1, 2]
    u0 = max(int(np.floor(u.min())) - pad, -width)
    v0 = max(int(np.floor(v.min())) - pad, -height)
    u1 = min(int(np.ceil(u.max())) + pad + 1, 2 * width)
    v1 = min(int(np.ceil(v.max())) + pad + 1, 2 * height)
    if u1 <= u0 or v1 <= v0:
        return Window(0, 0, 0, 0)
    return Window(u0, v0, u1 - u0, v1 - v0)


@dataclass(frozen=True)
class InstanceCrops:
    """Ground truth of one instance as the masks' part inside the image (``mask`` and ``mask_visib`` of
    the window's intersection with the image, corner at pixel (u0, v0); every pixel outside is 0) and its
    gt_info record: what the generator writes, without two full-size masks per instance."""

    u0: int
    v0: int
    mask: np.ndarray
    mask_visib: np.ndarray
    info: GtInfo

    def full(self, height: int, width: int, which: str = "mask", dtype=bool, value: int = 1) -> np.ndarray:
        """The full-size (height, width) ``which`` mask (``"mask"`` or ``"mask_visib"``) as ``dtype``, its
        pixels ``value`` (e.g. uint8 and 255: the PNG's pixels)."""
        crop = self.mask if which == "mask" else self.mask_visib
        out = np.zeros((height, width), dtype)
        h, w = crop.shape
        if h and w:
            out[self.v0:self.v0 + h, self.u0:self.u0 + w] = crop
            if value != 1:
                out[self.v0:self.v0 + h, self.u0:self.u0 + w] *= value
        return out


_NO_CROP = np.zeros((0, 0), bool)


def instance_window(vertices_o: np.ndarray, T_co: np.ndarray, K: np.ndarray, width: int, height: int
                    ) -> Window | None:
    """The window to render an instance alone in (:func:`projection_window` of its posed vertices), or None
    when nothing of it can be seen (behind the camera, or an empty window)."""
    vertices_c = vertices_o @ T_co[:3, :3].T + T_co[:3, 3]
    window = projection_window(vertices_c, K, width, height)
    if window is None or window.w == 0 or window.h == 0:
        return None
    return window


def instance_crops(window: Window | None, depth_large: np.ndarray | None, scene_dist: np.ndarray,
                   rays: np.ndarray) -> InstanceCrops:
    """Masks (inside the image) and gt_info of one instance from its object-alone depth ``depth_large``
    rendered in ``window`` (both None: nothing of it can be seen); ``scene_dist`` is the stored depth's
    distance image and ``rays`` ``ray_norms(K, W, H)``."""
    empty = (-1, -1, -1, -1)
    if window is None:
        return InstanceCrops(0, 0, _NO_CROP, _NO_CROP, GtInfo(empty, empty, 0, 0, 0, 0.0))
    H, W = scene_dist.shape
    sil_large = depth_large > 0
    px_all = int(np.count_nonzero(sil_large))
    # the part of the window inside the image
    iu0, iv0 = max(window.u0, 0), max(window.v0, 0)
    iu1, iv1 = min(window.u0 + window.w, W), min(window.v0 + window.h, H)
    px_valid = px_visib = 0
    bbox_visib = empty
    m = vis = _NO_CROP
    if iu1 > iu0 and iv1 > iv0:
        sub = depth_large[iv0 - window.v0:iv1 - window.v0, iu0 - window.u0:iu1 - window.u0]
        dist_gt = sub * rays[iv0:iv1, iu0:iu1]  # = ray_norms of the crop (the same integer pixel coordinates)
        dist_sc = scene_dist[iv0:iv1, iu0:iu1]
        m = dist_gt > 0
        vis = m & ((dist_gt - dist_sc <= VISIB_DELTA) | (dist_sc == 0))
        px_valid = int(np.count_nonzero(dist_sc[m] > 0))
        px_visib = int(np.count_nonzero(vis))
        if px_visib:
            bbox_visib = _mask_bbox(vis, iu0, iv0)
    bbox_obj = empty
    if px_visib:  # as calc_gt_info.py: an instance with no visible pixel gets no box, its silhouette's neither
        bbox_obj = _mask_bbox(sil_large, window.u0, window.v0)
    fract = px_visib / px_all if px_all else 0.0
    return InstanceCrops(iu0, iv0, m, vis, GtInfo(bbox_obj, bbox_visib, px_all, px_valid, px_visib, float(fract)))


def instance_ground_truth(renderer: OffscreenRenderer, data, geom_ids: np.ndarray, vertices_o: np.ndarray,
                          T_co: np.ndarray, scene_depth: np.ndarray, K: np.ndarray,
                          scene_dist: np.ndarray | None = None, rays: np.ndarray | None = None) -> InstanceGt:
    """Masks and gt_info of one instance. ``scene_depth`` (H, W, metres, 0 = none) is the stored depth;
    ``scene_dist`` (optional) its distance image and ``rays`` (optional) ``ray_norms(K, W, H)``, to share
    across instances."""
    H, W = scene_depth.shape
    if rays is None:
        rays = ray_norms(K, W, H)
    if scene_dist is None:
        scene_dist = scene_depth * rays
    window = instance_window(vertices_o, T_co, K, W, H)
    depth_large = None if window is None else renderer.render_alone(data, geom_ids, window)[1]
    c = instance_crops(window, depth_large, scene_dist, rays)
    return InstanceGt(c.full(H, W), c.full(H, W, "mask_visib"), c.info)
