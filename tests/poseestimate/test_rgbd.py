"""The RGB-D method on tiny real rendered scenes: ICP recovers a perturbed pose, the depth check rejects a pose
the depth contradicts, a can that SIFT cannot see (only depth and colour) is found by a depth hypothesis, the CSV
is written like sift's, and bad input (no depth images, a depth scale that does not fit) is refused with exit 2."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from posebop.images import read_depth, read_rgb
from posebop.results import read_results
from posebop.scene import read_camera_json, read_scene_camera, read_scene_gt
from posecore.geometry import relative_rotation_angle
from poseestimate.cli import main as estimate_main
from poseestimate.icp import icp_point_to_plane, normal_map, point_map
from poseestimate.templates import TemplateSettings, build_templates, load_templates, save_templates
from tests.poseestimate.helpers import tiny_static

CANDIDATES = (6, 9, 26)  # Cookies, GranolaBars (printed boxes), TomatoSauce (a can)
IN_SCENE = (6, 9)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return tiny_static(tmp_path_factory.mktemp("rgbd") / "TinyRgbd", 2, IN_SCENE, CANDIDATES)


@pytest.fixture(scope="module")
def templates(tiny, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("tpl") / "tpl.npz"
    save_templates(path, build_templates(tiny / "models", TemplateSettings(views=40)))
    return path


@pytest.fixture(scope="module")
def estimator(tiny, templates):
    from poseestimate.rgbd import RgbdEstimator
    from poserender.library import load_models

    cam = read_camera_json(tiny / "camera.json")
    est = RgbdEstimator(load_templates(templates), load_models(tiny / "models", CANDIDATES), cam.K, cam.width,
                        cam.height)
    yield est
    est.close()


def _frame(tiny, im=0):
    sc = tiny / "test" / "000000"
    cams = read_scene_camera(sc / "scene_camera.json")
    return (read_rgb(sc / f"rgb/{im:06d}.png"), read_depth(sc / f"depth/{im:06d}.png", cams[im].depth_scale),
            read_scene_gt(sc / "scene_gt.json")[im])


def test_icp_recovers_a_perturbed_pose(tiny, estimator):
    from scipy.spatial import cKDTree

    rgb, depth, gt = _frame(tiny)
    g = next(g for g in gt if g.obj_id == 9)
    P = point_map(depth, estimator.K)
    N = normal_map(P)
    ok = (depth > 0) & (np.linalg.norm(N, axis=2) > 0)
    T0 = g.T_co.copy()
    T0[:3, 3] += [0.006, -0.004, 0.008]  # 1.1 cm off
    c, s = np.cos(np.radians(4)), np.sin(np.radians(4))
    T0[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ T0[:3, :3]
    ren = estimator._render(9, T0)[1]
    r = icp_point_to_plane(estimator._visible_points(T0, ren), T0, cKDTree(P[ok]), P[ok], N[ok])
    assert np.linalg.norm(r.T[:3, 3] - g.T_co[:3, 3]) < 0.003
    assert np.degrees(relative_rotation_angle(r.T[:3, :3], g.T_co[:3, :3])) < 2.0


def test_depth_check_rejects_a_pose_the_depth_contradicts(tiny, estimator):
    _, depth, gt = _frame(tiny)
    g = next(g for g in gt if g.obj_id == 9)
    assert estimator._check(estimator._render(9, g.T_co)[1], depth) > 0.9
    T2 = g.T_co.copy()
    T2[:3, 3] *= 1.25  # behind the observed surface: hidden by nothing that is there
    assert estimator._check(estimator._render(9, T2)[1], depth) is None
    T3 = g.T_co.copy()
    T3[0, 3] += 0.3  # where there is only table
    assert estimator._check(estimator._render(9, T3)[1], depth) is None


def test_finds_both_objects_within_a_centimetre(tiny, estimator):
    rgb, depth, gt = _frame(tiny)
    ests = estimator.estimate(rgb, depth)
    found = {e.obj_id: e for e in ests}
    for g in gt:
        assert g.obj_id in found, f"object {g.obj_id} not found"
        e = found[g.obj_id]
        assert np.linalg.norm(e.T_co[:3, 3] - g.T_co[:3, 3]) < 0.01
    assert all(e.obj_id in IN_SCENE for e in ests)  # the can is not in the scene


@pytest.mark.parametrize("obj", IN_SCENE)
def test_an_object_the_features_miss_is_found_from_depth(tiny, estimator, obj):
    """Told that the other object is explained and this one was not found, the depth stage alone (segment,
    colour, orientation search, ICP, depth check) gives it, labelled right."""
    rgb, depth, gt = _frame(tiny)
    g = next(g for g in gt if g.obj_id == obj)
    other = next(g for g in gt if g.obj_id != obj)
    explained = estimator._render(other.obj_id, other.T_co)[1] > 0
    P = point_map(depth, estimator.K)
    hyp = estimator._depth_hypotheses(rgb, depth, P, normal_map(P), depth > 0, explained, {other.obj_id})
    assert [h.obj_id for h in hyp] == [obj] and hyp[0].inliers == 0
    assert np.linalg.norm(hyp[0].T_co[:3, 3] - g.T_co[:3, 3]) < 0.015


def test_cli_writes_csv_and_sidecar(tiny, templates, tmp_path, capsys):
    assert estimate_main([
        "run", str(tiny), "--method", "rgbd", "--out", str(tmp_path), "--templates", str(templates), "--quiet"]) == 0
    csv = tmp_path / "rgbd_TinyRgbd-test.csv"
    rows, _ = read_results(csv)
    assert rows and {r.obj_id for r in rows} <= set(CANDIDATES) and all(r.time > 0 for r in rows)
    side = json.loads((tmp_path / "rgbd_TinyRgbd-test.sidecar.json").read_text())
    assert side["rows"] == len(rows) and min(side["columns"]["n_px"]) > 100


def _copy(tiny, tmp_path) -> Path:
    bad = tmp_path / "Bad"
    shutil.copytree(tiny, bad)
    return bad


def test_no_depth_images_refused(tiny, templates, tmp_path, capsys):
    bad = _copy(tiny, tmp_path)
    shutil.rmtree(bad / "test/000000/depth")
    out = tmp_path / "out"
    assert estimate_main(["run", str(bad), "--method", "rgbd", "--out", str(out), "--templates", str(templates),
                          "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "depth" in err[0] and "missing" in err[0]
    assert not list(out.glob("*.csv"))


@pytest.mark.parametrize("scale", [100.0, 1e-4, "1.0"])  # depths of kilometres, of a millimetre; not a number
def test_depth_scale_that_does_not_fit_refused(tiny, templates, tmp_path, capsys, scale):
    bad = _copy(tiny, tmp_path)
    cam_file = bad / "test/000000/scene_camera.json"
    cams = json.loads(cam_file.read_text())
    for v in cams.values():
        v["depth_scale"] = scale
    cam_file.write_text(json.dumps(cams))
    out = tmp_path / "out"
    assert estimate_main(["run", str(bad), "--method", "rgbd", "--out", str(out), "--templates", str(templates),
                          "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "depth_scale" in err[0] and "scene_camera.json" in err[0]
    assert not list(out.glob("*.csv"))
