"""The edges where the writer's ground truth is right but a strict check would call it wrong (found on the full
SynthHOPE datasets): a nearly invisible object that only grazes the image border, and a silhouette-edge pixel
that the object-alone render covers and the scene render misses (a rasterisation tie between two projections).
Checked on a real tiny render; the same checks still catch the faults they are there for."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from posebop.images import depth_to_png, read_depth, read_mask, write_png
from posebop.layout import DatasetLayout
from posebop.models import model_path, read_ply
from posebop.scene import read_camera_json, read_scene_camera, read_scene_gt
from synth.validate import (
    MASK_FRACTION_MIN,
    ValidationReport,
    _check_instance,
    silhouette_edge,
    surface_points,
    validate_dataset,
)


def _instances(root: Path):
    """(T_co, surface points, mask, mask_visib, depth) of every instance of scene 0 with a silhouette away from
    the image border."""
    lay = DatasetLayout(root)
    cams = read_scene_camera(lay.scene_file(0, "scene_camera.json"))
    for im_id, insts in sorted(read_scene_gt(lay.scene_file(0, "scene_gt.json")).items()):
        depth = read_depth(lay.depth(0, im_id), cams[im_id].depth_scale)
        for gt_id, inst in enumerate(insts):
            mask = read_mask(lay.mask(0, im_id, gt_id))
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            if len(rows) < 6 or rows[0] == 0 or cols[0] == 0 or rows[-1] == mask.shape[0] - 1 \
                    or cols[-1] == mask.shape[1] - 1:
                continue
            pts = surface_points(read_ply(model_path(lay.models_dir, inst.obj_id)))
            yield inst.T_co, pts, mask, read_mask(lay.mask_visib(0, im_id, gt_id)), depth


def _old_fraction(pts, T_co, K, mask) -> float:
    """The share of in-image surface points with a mask pixel in their 3x3 neighbourhood, the outside of the image
    counting as empty (the rule that failed on the grazing instances)."""
    pc = pts @ T_co[:3, :3].T + T_co[:3, 3]
    u = np.round(K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]).astype(int)
    v = np.round(K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]).astype(int)
    H, W = mask.shape
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    pad = np.pad(mask, 1)
    hit = np.zeros(int(inside.sum()), bool)
    for dv in (-1, 0, 1):
        for du in (-1, 0, 1):
            hit |= pad[v[inside] + 1 + dv, u[inside] + 1 + du]
    return float(hit.mean()) if inside.sum() >= 3 else 1.0


def test_an_object_that_only_grazes_the_image_border_agrees_with_its_mask(tiny_dataset):
    """Cutting the image just below the top rows of a silhouette makes it graze the bottom border exactly as the
    nearly invisible instances of SynthHOPE do (same pose, same rendered mask, the rows below unknown)."""
    K = read_camera_json(DatasetLayout(tiny_dataset).camera_json).K
    cuts = old_failures = 0
    for T_co, pts, mask, visib, depth in _instances(tiny_dataset):
        top = int(np.flatnonzero(mask.any(axis=1))[0])
        for keep in (1, 2, 3):  # image rows 0..top+keep-1: 1-3 rows of the silhouette left
            h = top + keep
            report = ValidationReport(tiny_dataset)
            near = np.where(depth[:h] > 0, depth[:h], np.inf)
            _check_instance(report, "cut", pts, T_co, K, mask[:h], visib[:h], near)
            assert report.ok, f"{report} (silhouette cut to {keep} rows)"
            cuts += 1
            old_failures += _old_fraction(pts, T_co, K, mask[:h]) < MASK_FRACTION_MIN
        # the check still sees a wrong pose at the border: 8 px to the side
        T_bad = T_co.copy()
        T_bad[0, 3] += 8 * T_co[2, 3] / K[0, 0]
        report = ValidationReport(tiny_dataset)
        full = np.where(depth > 0, depth, np.inf)
        _check_instance(report, "shifted", pts, T_bad, K, mask, visib, full)
        assert "fall in the mask" in str(report)
    assert cuts >= 6
    assert old_failures > 0  # the cut images are the edge case: the old rule refused some of them


def _copy(src: Path, dst: Path) -> DatasetLayout:
    shutil.copytree(src, dst)
    return DatasetLayout(dst)


def _blank_depth_pixel(lay: DatasetLayout, edge: bool) -> tuple[int, int]:
    """Set the depth of one mask_visib pixel of an instance of image 1 to 0 (no surface) where no other mask lies,
    on the silhouette's edge or inside it, and keep px_count_valid as the writer counts it; returns (gt id,
    visible pixels)."""
    cams = read_scene_camera(lay.scene_file(0, "scene_camera.json"))
    n = len(read_scene_gt(lay.scene_file(0, "scene_gt.json"))[1])
    masks = [read_mask(lay.mask(0, 1, g)) for g in range(n)]
    for g in range(n):
        visib = read_mask(lay.mask_visib(0, 1, g))
        alone = visib & (np.sum(masks, axis=0) == 1)
        on_edge = silhouette_edge(masks[g])
        candidates = np.argwhere(alone & (on_edge if edge else ~on_edge))
        if not len(candidates):
            continue
        y, x = candidates[len(candidates) // 2]
        scale = cams[1].depth_scale
        depth = read_depth(lay.depth(0, 1), scale)
        depth[y, x] = 0.0
        write_png(lay.depth(0, 1), depth_to_png(depth, scale))
        path = lay.scene_file(0, "scene_gt_info.json")
        info = json.loads(path.read_text())
        info["1"][g]["px_count_valid"] -= 1
        path.write_text(json.dumps(info))
        return g, int(visib.sum())
    raise AssertionError("no instance with a pixel of its own")


def test_a_silhouette_edge_pixel_without_scene_depth_is_a_render_tie_not_a_lost_depth(tiny_dataset, tmp_path):
    lay = _copy(tiny_dataset, tmp_path / "edge")
    _blank_depth_pixel(lay, edge=True)
    report = validate_dataset(lay.root)
    assert report.ok, str(report)


def test_a_pixel_without_depth_inside_a_visible_silhouette_is_still_named(tiny_dataset, tmp_path):
    lay = _copy(tiny_dataset, tmp_path / "inner")
    g, n_visib = _blank_depth_pixel(lay, edge=False)
    text = str(validate_dataset(lay.root))
    assert f"scene 0 image 1 gt {g} (obj" in text and f"1 of {n_visib} mask_visib pixels have no depth" in text


def test_silhouette_edge_is_the_inner_boundary_and_not_the_image_border():
    mask = np.zeros((5, 6), bool)
    mask[1:4, 1:5] = True
    mask[:, 5] = True  # touches the right border and the top and bottom ones
    edge = silhouette_edge(mask)
    assert not edge[2, 2] and not edge[2, 3]  # inside
    assert edge[1, 1] and edge[3, 4] and edge[0, 5]
    assert not edge[2, 5]  # on the image border with the mask on both sides: not the silhouette's edge
    assert not (edge & ~mask).any()


def test_a_depth_lost_all_along_a_silhouette_edge_is_still_named(tiny_dataset, tmp_path):
    """Ties are a pixel here and there; an eroded depth image (every edge pixel of an object blank) is a fault."""
    lay = _copy(tiny_dataset, tmp_path / "eroded")
    cams = read_scene_camera(lay.scene_file(0, "scene_camera.json"))
    mask, visib = read_mask(lay.mask(0, 1, 0)), read_mask(lay.mask_visib(0, 1, 0))
    scale = cams[1].depth_scale
    depth = read_depth(lay.depth(0, 1), scale)
    depth[silhouette_edge(mask) & visib] = 0.0
    write_png(lay.depth(0, 1), depth_to_png(depth, scale))
    text = str(validate_dataset(lay.root))
    assert "scene 0 image 1 gt 0 (obj" in text and "mask_visib pixels have no depth" in text
