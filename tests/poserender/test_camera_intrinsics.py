"""The MuJoCo camera reproduces the requested pinhole K exactly, and window renders equal full renders."""

import mujoco
import numpy as np
import pytest

from poserender.camera import R_CV_MJ, configure_camera, rotation_to_quat_wxyz
from poserender.renderer import OffscreenRenderer, Window

W, H = 160, 120
K = np.array([[150.0, 0.0, 71.37], [0.0, 143.5, 52.81], [0.0, 0.0, 1.0]])  # off-centre principal point


def _plane_model(normal: np.ndarray, dist: float) -> mujoco.MjModel:
    """A camera at the world origin (OpenCV frame = world) facing a thin tilted slab n.X = dist."""
    s = mujoco.MjSpec()
    s.visual.global_.offwidth = 640
    s.visual.global_.offheight = 640
    s.visual.map.znear = 0.01
    s.visual.quality.offsamples = 0  # no MSAA: resolved multisample depth is offset by a sub-pixel
    s.stat.extent = 1.0
    z = normal / np.linalg.norm(normal)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    body = s.worldbody.add_body(pos=(z * (dist + 0.001)).tolist(), quat=rotation_to_quat_wxyz(R).tolist())
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[5, 5, 0.001])
    cam_body = s.worldbody.add_body(name="camera")
    for name in ("main", "crop"):
        cam = cam_body.add_camera(name=name, quat=rotation_to_quat_wxyz(R_CV_MJ).tolist())
        configure_camera(cam, K, W, H)
    # a second small object so that window renders have something to show
    blob = s.worldbody.add_body(name="blob", pos=[0.03, -0.02, 0.4])
    blob.add_geom(name="blob_geom", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[0.03, 0.02, 0.025])
    return s.compile()


def _render_depth(normal, dist):
    model = _plane_model(np.asarray(normal, float), dist)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    r = OffscreenRenderer(model, W, H)
    try:
        _, depth = r.render_rgbd(data, visible_groups=(0,))
    finally:
        r.close()
    return depth


def test_K_recovered_from_tilted_planes_to_a_hundredth_of_a_pixel():
    # For a plane n.X = d seen by a pinhole camera, 1/z = a u + b v + c is linear in the pixel with
    # a = n0 / (fx d), b = n1 / (fy d), c = (n2 - n0 cx / fx - n1 cy / fy) / d: two planes give fx, fy, cx, cy.
    planes = [(np.array([0.35, -0.2, 1.0]), 0.9), (np.array([-0.25, 0.3, 1.0]), 1.1)]
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    rows = []
    for n, d in planes:
        depth = _render_depth(n, d)
        sel = depth > 0.6  # the ellipsoid sits in front at 0.4 m: fit on the plane's pixels only
        A = np.stack([u[sel], v[sel], np.ones(sel.sum())], axis=1)
        coef, *_ = np.linalg.lstsq(A, 1.0 / depth[sel], rcond=None)
        nn = n / np.linalg.norm(n)
        rows.append((nn, d, coef))
    fx = np.mean([nn[0] / (a * d) for nn, d, (a, b, c) in rows])
    fy = np.mean([nn[1] / (b * d) for nn, d, (a, b, c) in rows])
    # c d - n2 = -(n0/fx) cx - (n1/fy) cy : two equations for cx, cy
    M = np.array([[-nn[0] / fx, -nn[1] / fy] for nn, d, _ in rows])
    rhs = np.array([coef[2] * d - nn[2] for nn, d, coef in rows])
    cx, cy = np.linalg.solve(M, rhs)
    assert fx == pytest.approx(K[0, 0], abs=0.01)
    assert fy == pytest.approx(K[1, 1], abs=0.01)
    assert cx == pytest.approx(K[0, 2], abs=0.01)
    assert cy == pytest.approx(K[1, 2], abs=0.01)


def test_window_render_is_an_exact_crop_of_the_full_render():
    model = _plane_model(np.array([0.0, 0.0, 1.0]), 1.0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    r = OffscreenRenderer(model, W, H)
    try:
        blob = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "blob_geom")])
        full = r.render_alone(data, blob, Window(0, 0, W, H))[1]
        ys, xs = np.nonzero(full)
        win = Window(int(xs.min()) - 3, int(ys.min()) - 2, int(xs.max() - xs.min()) + 7, int(ys.max() - ys.min()) + 5)
        crop = r.render_alone(data, blob, win)[1]
        # a window reaching outside the image (for px_count_all) holds the same pixels where they overlap
        wide = r.render_alone(data, blob, Window(-W, -H, 3 * W, 3 * H))[1]
    finally:
        r.close()
    ref = full[win.v0:win.v0 + win.h, win.u0:win.u0 + win.w]
    assert np.array_equal(ref > 0, crop > 0)
    assert np.abs(ref - crop).max() < 1e-4
    assert np.array_equal(wide[H:2 * H, W:2 * W] > 0, full > 0)
    assert (wide > 0).sum() == (full > 0).sum()  # the blob is fully inside the image


def test_flat_object_alone_depth_equals_the_shaded_one():
    # object-alone renders use MuJoCo's segmentation mode (no lighting, no textures): the depth must be the
    # shaded render's to the last bit, on textured HOPE meshes seen from a moving camera
    from poserender.backend import select_backend

    select_backend()
    from poserender.scene import BuiltScene, SceneSpec
    from synth.bundled import bundled_config
    from synth.config import load_config
    from synth.generate import intrinsics_matrix, load_scene_models
    from synth.groundtruth import projection_window
    from synth.plan import plan_scene

    cfg = load_config(bundled_config("synth_hope_static"), ["scene.objects.count=[6, 6]", "scene.frames=4"])
    models = load_scene_models(cfg)
    plan = plan_scene(cfg, 0, models)
    Kd, (w, h) = intrinsics_matrix(cfg), (cfg.scene.camera.intrinsics.width, cfg.scene.camera.intrinsics.height)
    objs = [models[i] for i in plan.obj_ids]
    built = BuiltScene(SceneSpec(objects=objs, K=Kd, width=w, height=h, table_texture=plan.table_texture,
                                 background=plan.background))
    r = OffscreenRenderer(built.model, w, h)
    compared = 0
    try:
        for k in range(cfg.scene.frames):
            built.set_poses(plan.T_wc[k], list(plan.T_wo[k]), [])
            T_cw = np.linalg.inv(plan.T_wc[k])
            for i, obj in enumerate(objs):
                T_co = T_cw @ plan.T_wo[k, i]
                win = projection_window(obj.vertices @ T_co[:3, :3].T + T_co[:3, 3], Kd, w, h)
                if win is None or win.w == 0:
                    continue
                r.flat_alone_depth = True
                flat = r.render_alone(built.data, built.object_geoms[i], win)[1]
                r.flat_alone_depth = False
                shaded = r.render_alone(built.data, built.object_geoms[i], win)[1]
                assert np.array_equal(flat, shaded)
                compared += int((flat > 0).any())
    finally:
        r.close()
    assert compared >= 12


def test_alone_render_with_K_per_call_matches_the_models_camera():
    # the one object-alone render serves both kinds of scene: the model's own camera (the dataset scenes' masks)
    # and intrinsics given with each render (VSD's model scene); both see the same pixels, in both readouts
    model = _plane_model(np.array([0.0, 0.0, 1.0]), 1.0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    blob = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "blob_geom")])
    win = Window(40, 30, 70, 50)
    for readout in ("zero-near", "zero-far"):
        r = OffscreenRenderer(model, W, H, depth_readout=readout)
        try:
            own = r.render_alone(data, blob, win)[1]
            per_call = r.render_alone(data, blob, win, K=K)[1]
            full = r.render_alone(data, blob)[1]  # the main camera, the whole image
        finally:
            r.close()
        assert (own > 0).sum() == (full > 0).sum() > 150  # the whole blob
        assert np.array_equal(own > 0, per_call > 0)
        assert np.abs(own - per_call).max() < 1e-5
        assert np.abs(full[30:80, 40:110] - own).max() < 1e-4
    with pytest.raises(ValueError, match="depth_readout"):
        OffscreenRenderer(model, W, H, depth_readout="float16")
