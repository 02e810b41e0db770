"""The VSD depth renderer: rendered depth equals ray casting of the triangles (MuJoCo's mesh re-centring is
compensated), crops equal the full render, and only the requested object appears."""

import numpy as np
import pytest
import trimesh

W, H = 160, 120
K = np.array([[150.0, 0, 78.3], [0, 151.0, 61.7], [0, 0, 1]])


def raycast_depth(verts_c, faces, K, W, H):
    """Planar z of the nearest hit per pixel centre (0 = miss), Moller-Trumbore over all triangles."""
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    dirs = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones(uu.shape)], -1).reshape(-1, 3)
    best = np.full(len(dirs), np.inf)
    for f in faces:
        v0, v1, v2 = verts_c[f]
        e1, e2 = v1 - v0, v2 - v0
        p = np.cross(dirs, e2)
        det = p @ e1
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = -v0
        u = (p @ s) * inv
        q = np.cross(s, e1)
        v = (dirs @ q) * inv
        t = (q @ e2) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        best = np.where(hit & (t < best), t, best)
    best[~np.isfinite(best)] = 0
    return best.reshape(H, W)


@pytest.fixture(scope="module")
def renderer():
    from poserender.alone import ModelDepthRenderer, RenderMesh

    box = trimesh.creation.box([0.1, 0.06, 0.04])
    off = np.asarray(box.vertices) + [0.012, 0.006, -0.003]  # origin away from the centre of mass
    cyl = trimesh.creation.cylinder(0.03, 0.1, sections=24)
    r = ModelDepthRenderer({1: RenderMesh(off, box.faces), 2: RenderMesh(np.asarray(cyl.vertices), cyl.faces)}, W, H)
    yield r, {1: (off, np.asarray(box.faces)), 2: (np.asarray(cyl.vertices), np.asarray(cyl.faces))}
    r.close()


def _pose(angle, axis, t):
    T = np.eye(4)
    T[:3, :3] = trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]
    T[:3, 3] = t
    return T


@pytest.mark.parametrize("obj_id", [1, 2])
def test_depth_matches_ray_casting(renderer, obj_id):
    ren, meshes = renderer
    v, f = meshes[obj_id]
    T = _pose(0.7, [1, 0.3, 0.2], [0.03, -0.02, 0.45])
    ref = raycast_depth(v @ T[:3, :3].T + T[:3, 3], f, K, W, H)
    full = ren.render(obj_id, T, K)
    assert ((ref > 0) != (full > 0)).sum() <= 2  # at most a pixel on an edge
    both = (ref > 0) & (full > 0)
    assert both.sum() > 300
    assert np.abs(ref - full)[both].max() < 1e-5


def test_crop_equals_full_and_only_one_object(renderer):
    ren, _ = renderer
    T1 = _pose(0.4, [0, 1, 1], [0.0, 0.0, 0.5])
    T2 = _pose(0.2, [1, 0, 0], [0.0, 0.0, 0.4])  # in front of object 1
    ren.render(2, T2, K)
    full1 = ren.render(1, T1, K)                    # object 2 must have been parked
    assert np.abs(full1[full1 > 0] - 0.5).max() < 0.06
    crop = ren.render_full(1, T1, K)
    assert np.abs(crop - full1).max() < 1e-6
    u0, v0, w, h = ren.window(1, T1, K)
    assert w < W and h < H
    assert (full1 > 0).sum() == (full1[v0:v0 + h, u0:u0 + w] > 0).sum()
    behind = _pose(0.0, [1, 0, 0], [0.0, 0.0, -1.0])
    assert ren.window(1, behind, K) is None
    assert ren.render_full(1, behind, K).max() == 0


_RENDER_GT_CROPS = """
import sys
import numpy as np
from poseeval.dataset import EvalDataset
from poseeval.scoring import ScoringCache

ds = EvalDataset(sys.argv[1])
cam = ds.camera()
out = {}
with ScoringCache() as cache:
    _, ren = cache.renderer(ds, cam.width, cam.height)
    for sid in ds.layout.scene_ids():
        sc = ds.scene(sid)
        for im, gts in sc.gt.items():
            for g, gt in enumerate(gts):
                for shift in (0.0, 0.004):  # the GT pose and one beside it (an estimate)
                    T = gt.T_co.copy()
                    T[0, 3] += shift
                    res = ren.render_cropped(gt.obj_id, T, sc.camera[im].K)
                    if res is not None:
                        out[f"{sid}_{im}_{g}_{shift}"] = res[0]
                        out[f"{sid}_{im}_{g}_{shift}_win"] = np.array(res[1])
np.savez(sys.argv[2], **out)
"""


def test_worker_rasteriser_setting_gives_the_same_depth(tmp_path):
    # the scoring workers rasterise in the drawing thread (LP_NUM_THREADS from scoring's worker env); the crops
    # must be those of a rasteriser thread, to the bit
    import os
    import subprocess
    import sys

    from evaldata import make_dataset

    from poseeval.scoring import _WORKER_ENV

    root = tmp_path / "ds"
    make_dataset(root, n_scenes=1, n_images=3)
    got = {}
    for lp in (_WORKER_ENV["LP_NUM_THREADS"], "1"):
        path = tmp_path / f"lp{lp}.npz"
        subprocess.run([sys.executable, "-c", _RENDER_GT_CROPS, str(root), str(path)], check=True,
                       env={**os.environ, "LP_NUM_THREADS": lp})
        with np.load(path) as z:
            got[lp] = {k: z[k] for k in z.files}
    worker, threaded = got[_WORKER_ENV["LP_NUM_THREADS"]], got["1"]
    assert worker.keys() == threaded.keys() and len(worker) >= 12
    for k in worker:
        assert worker[k].dtype == threaded[k].dtype and worker[k].tobytes() == threaded[k].tobytes(), k
