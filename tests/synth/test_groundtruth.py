"""Ground truth agrees with the rendering: poses, masks, depth, visibility (bop_toolkit definitions)."""

import numpy as np

from posebop.images import read_depth, read_mask
from posebop.layout import DatasetLayout
from posebop.models import model_path, read_ply
from posebop.scene import read_camera_json, read_scene_gt, read_scene_gt_info


def _frames(root):
    lay = DatasetLayout(root)
    cam = read_camera_json(lay.camera_json)
    gt = read_scene_gt(lay.scene_file(0, "scene_gt.json"))
    info = read_scene_gt_info(lay.scene_file(0, "scene_gt_info.json"))
    return lay, cam, gt, info


def test_projected_vertices_land_in_mask_and_depth_matches_pose_within_1mm(tiny_dataset):
    lay, cam, gt, _ = _frames(tiny_dataset)
    K = cam.K
    errors = []
    for im_id, insts in gt.items():
        depth = read_depth(lay.depth(0, im_id), cam.depth_scale)
        for gt_id, inst in enumerate(insts):
            mesh = read_ply(model_path(lay.models_dir, inst.obj_id))
            R, t = inst.T_co[:3, :3], inst.T_co[:3, 3]
            vc = mesh.vertices @ R.T + t
            u, v = K[0, 0] * vc[:, 0] / vc[:, 2] + K[0, 2], K[1, 1] * vc[:, 1] / vc[:, 2] + K[1, 2]
            ui, vi = np.round(u).astype(int), np.round(v).astype(int)
            inside = (ui >= 1) & (ui < cam.width - 1) & (vi >= 1) & (vi < cam.height - 1)
            mask = read_mask(lay.mask(0, im_id, gt_id))
            grown = mask | np.roll(mask, 1, 0) | np.roll(mask, -1, 0) | np.roll(mask, 1, 1) | np.roll(mask, -1, 1)
            assert grown[vi[inside], ui[inside]].all(), "a projected vertex falls outside the object's mask"
            # depth: at the pixel nearest the projected centroid of every face that faces the camera, when that
            # pixel centre lies inside the face's projection, the face's plane gives the exact depth along the
            # pixel's ray. Nothing visible of this object lies behind it; where unoccluded, the depth matches.
            visib = read_mask(lay.mask_visib(0, im_id, gt_id))
            tri = vc[mesh.faces]
            centre = tri.mean(axis=1)
            normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-12
            facing = np.einsum("fi,fi->f", normal, -centre / np.linalg.norm(centre, axis=1, keepdims=True)) > 0.3
            for f in np.nonzero(facing)[0]:
                px = np.round(K[0, 0] * centre[f, 0] / centre[f, 2] + K[0, 2]).astype(int)
                py = np.round(K[1, 1] * centre[f, 1] / centre[f, 2] + K[1, 2]).astype(int)
                if not (0 <= px < cam.width and 0 <= py < cam.height and visib[py, px]):
                    continue
                ray = np.array([(px - K[0, 2]) / K[0, 0], (py - K[1, 2]) / K[1, 1], 1.0])
                p2 = tri[f, :, :2] / tri[f, :, 2:]  # the triangle in normalised image coordinates
                T = np.array([p2[1] - p2[0], p2[2] - p2[0]]).T
                b1, b2 = np.linalg.solve(T, ray[:2] - p2[0])
                if min(b1, b2, 1 - b1 - b2) < 0.02:  # the pixel centre is not well inside this face
                    continue
                z = normal[f] @ centre[f] / (normal[f] @ ray)
                d = depth[py, px]
                assert d < z + 0.001, "the surface seen lies behind a front-facing face of the object"
                if d > z - 0.005:  # unoccluded (not hidden behind another part of the scene)
                    errors.append(abs(d - z))
    errors = np.array(errors)
    assert len(errors) > 50
    assert np.median(errors) < 0.0003 and np.percentile(errors, 99) < 0.001


def test_mask_visib_inside_mask_and_visib_fract_matches_masks(tiny_dataset):
    lay, _, gt, info = _frames(tiny_dataset)
    for im_id, insts in gt.items():
        for gt_id in range(len(insts)):
            mask = read_mask(lay.mask(0, im_id, gt_id))
            visib = read_mask(lay.mask_visib(0, im_id, gt_id))
            inf = info[im_id][gt_id]
            assert not np.any(visib & ~mask)
            assert inf.px_count_visib == visib.sum()
            assert inf.px_count_all >= mask.sum()
            if inf.px_count_all:
                assert inf.visib_fract == inf.px_count_visib / inf.px_count_all


def test_truncated_unoccluded_object_has_visib_fract_below_one(tmp_path):
    """One object alone, half outside the image: px_count_all counts the outside part (3x canvas)."""
    from poserender.library import load_models
    from synth.generate import plan_scene, render_scene
    from tests.synth.conftest import tiny_config

    cfg = tiny_config("scene.objects.ids=[1]", "scene.objects.count=[1, 1]", "scene.frames=1")
    models = load_models(None)
    plan = plan_scene(cfg, 0, models)
    # move the object along the camera's x axis so that its centre projects onto the image's last column
    T_wc = plan.T_wc[0]
    T_co = np.linalg.inv(T_wc) @ plan.T_wo[0, 0]
    intr = cfg.scene.camera.intrinsics
    T_co[0, 3] = (intr.width - 1 - intr.cx) * T_co[2, 3] / intr.fx
    T_co[1, 3] = 0.0
    # slide it along its viewing ray towards the camera until it floats above the table (nothing occludes it)
    while ((T_wc @ T_co)[:3, :3] @ models[1].vertices.T)[2].min() + (T_wc @ T_co)[2, 3] < 0.005:
        T_co[:3, 3] *= 0.95
    plan.T_wo[0, 0] = T_wc @ T_co
    render_scene(cfg, plan, models, tmp_path)
    info = read_scene_gt_info(tmp_path / "scene_gt_info.json")[0][0]
    mask = read_mask(tmp_path / "mask" / "000000_000000.png")
    assert info.px_count_visib == mask.sum() > 0  # nothing occludes it: everything in the image is visible
    assert 0.3 < info.visib_fract < 0.7
    assert info.bbox_obj[0] + info.bbox_obj[2] >= intr.width  # the full silhouette reaches past the border
