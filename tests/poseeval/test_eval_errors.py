"""Hand-computed cases for the BOP error functions and the greedy matching (pure numpy, no rendering)."""

import math

import numpy as np
import pytest
import trimesh

from posebop.models import ModelInfo, symmetry_transformations
from poseeval import errors as E
from poseeval.matching import match_greedy, top_estimates, valid_gt_mask


def _box_pts(sx=60.0, sy=40.0, sz=30.0):
    return np.asarray(trimesh.creation.box([sx, sy, sz]).vertices)


def _pose(R=None, t=(0.0, 0.0, 500.0)):
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return T


def _rz(a):
    return trimesh.transformations.rotation_matrix(a, [0, 0, 1])[:3, :3]


def test_bop19_threshold_values_match_numpy_arange():
    assert len(E.VSD_TAUS) == len(E.VSD_THRESHOLDS) == len(E.MSSD_THRESHOLDS) == len(E.MSPD_THRESHOLDS) == 10
    assert E.VSD_TAUS[2] == np.arange(0.05, 0.51, 0.05)[2] and E.MSPD_THRESHOLDS[-1] == 50.0


def test_mssd_identity_translation_rotation():
    pts = _box_pts()
    T = _pose(_rz(0.3))
    assert E.mssd(T, T, pts) == pytest.approx(0.0, abs=1e-9)
    T2 = T.copy()
    T2[:3, 3] += [7.0, 0.0, 0.0]
    assert E.mssd(T2, T, pts) == pytest.approx(7.0)
    # 90 deg about z for a 60 x 40 box: corner (30, 20) goes to (-20, 30): distance sqrt(50^2 + 10^2).
    T3 = _pose(_rz(math.pi / 2))
    assert E.mssd(T3, _pose(), pts) == pytest.approx(math.hypot(50.0, 10.0))


def test_mssd_symmetric_objects():
    pts = _box_pts()
    S = np.diag([-1.0, -1.0, 1.0, 1.0])  # 180 deg about z
    info = ModelInfo(1, 80.0, np.zeros(3), np.ones(3), (S,), ())
    syms = symmetry_transformations(info)
    T_gt = _pose(_rz(0.4), (10.0, -5.0, 480.0))
    T_est = T_gt @ S
    assert E.mssd(T_est, T_gt, pts) > 10.0
    assert E.mssd(T_est, T_gt, pts, syms) == pytest.approx(0.0, abs=1e-9)
    # continuous z symmetry: a rotation by one discretisation step is exactly a symmetry
    cyl = np.asarray(trimesh.creation.cylinder(radius=20.0, height=60.0, sections=32).vertices)
    cinfo = ModelInfo(2, 70.0, np.zeros(3), np.ones(3), (), ((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
    csyms = symmetry_transformations(cinfo)
    assert len(csyms) == 315
    T_e = T_gt @ _pose(_rz(17 * 2 * math.pi / 315), (0, 0, 0))
    assert E.mssd(T_e, T_gt, cyl, csyms) == pytest.approx(0.0, abs=1e-9)
    assert E.mspd(T_e, T_gt, np.diag([500.0, 500.0, 1.0]), cyl, csyms) == pytest.approx(0.0, abs=1e-9)


def test_mspd_known_translation():
    pts = _box_pts()
    K = np.array([[500.0, 0, 320.0], [0, 500.0, 240.0], [0, 0, 1]])
    T = _pose(None, (0.0, 0.0, 500.0))
    T2 = T.copy()
    T2[:3, 3] += [10.0, 0.0, 0.0]
    # pure x shift: every vertex moves by fx * dx / z; the nearest vertices (z = 500 - 15) move most
    assert E.mspd(T2, T, K, pts) == pytest.approx(500.0 * 10.0 / 485.0)
    assert E.mspd(T, T, K, pts) == pytest.approx(0.0, abs=1e-9)


def test_pruned_min_max_equals_brute_force():
    rng = np.random.default_rng(3)
    pts = np.asarray(trimesh.creation.cylinder(radius=20.0, height=60.0, sections=40).vertices)
    pts = np.vstack([pts, rng.uniform(-20, 20, size=(500, 3))])
    S = np.diag([1.0, -1.0, -1.0, 1.0])
    info = ModelInfo(2, 70.0, np.zeros(3), np.ones(3), (S,), ((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
    syms = symmetry_transformations(info)
    K = np.array([[600.0, 0, 320.0], [0, 600.0, 240.0], [0, 0, 1]])
    from scipy.spatial import ConvexHull

    hull = pts[ConvexHull(pts).vertices]
    for _ in range(5):
        q = rng.normal(size=4)
        R = trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
        T_gt = _pose(R, (rng.uniform(-50, 50), rng.uniform(-50, 50), 500.0))
        T_est = T_gt @ _pose(_rz(rng.uniform(0, 6.3)), rng.normal(size=3) * 3)
        brute3 = min(np.linalg.norm(E.transform_points(T_est, pts) - E.transform_points(T_gt @ s, pts), axis=1).max()
                     for s in syms)
        brute2 = min(np.linalg.norm(E.project_points(K, T_est, pts) - E.project_points(K, T_gt @ s, pts),
                                    axis=1).max() for s in syms)
        assert E.mssd(T_est, T_gt, pts, syms) == pytest.approx(brute3, rel=1e-12)
        assert E.mssd(T_est, T_gt, hull, syms) == pytest.approx(brute3, rel=1e-12)  # hull vertices are exact
        assert E.mspd(T_est, T_gt, K, pts, syms) == pytest.approx(brute2, rel=1e-12)
        capped = E.mspd(T_est, T_gt, K, pts, syms, cap=1e-3)
        assert capped >= 1e-3 or capped == pytest.approx(brute2)


def test_add_adds_auc():
    pts = _box_pts()
    T = _pose()
    T2 = T.copy()
    T2[:3, 3] += [0.0, 4.0, 0.0]
    assert E.add(T2, T, pts) == pytest.approx(4.0)
    # 180 deg about z maps the box's vertices onto themselves: ADD-S 0, ADD > 0
    T3 = _pose(_rz(math.pi))
    assert E.adds(T3, T, pts) == pytest.approx(0.0, abs=1e-9)
    assert E.add(T3, T, pts) > 10
    assert E.auc(np.array([0.0, 0.0]), 0.1) == pytest.approx(1.0)
    assert E.auc(np.array([np.inf]), 0.1) == 0.0
    assert E.auc(np.array([0.05]), 0.1) == pytest.approx(0.5, abs=1e-3)


def test_overlapping_sphere_projections():
    assert E.overlapping_sphere_projections(50.0, np.array([0.0, 0, 500]), np.array([10.0, 0, 500]))
    assert not E.overlapping_sphere_projections(50.0, np.array([0.0, 0, 500]), np.array([300.0, 0, 500]))
    assert not E.overlapping_sphere_projections(50.0, np.array([0.0, 0, 0]), np.array([0.0, 0, 500]))


def test_depth_to_distance_crop_offset():
    K = np.array([[100.0, 0, 4.5], [0, 100.0, 3.5], [0, 0, 1]])
    d = np.full((8, 10), 1000.0)
    full = E.depth_to_distance(d, K)
    assert full[3, 4] == pytest.approx(1000.0 * math.sqrt(1 + 0.005 ** 2 * 2))
    assert np.allclose(E.depth_to_distance(d[2:5, 3:9], K, (3, 2)), full[2:5, 3:9])
    assert E.depth_to_distance(np.zeros((2, 2)), K).max() == 0


def _square(shape, v0, u0, n, value):
    d = np.zeros(shape)
    d[v0:v0 + n, u0:u0 + n] = value
    return d


def test_vsd_hand_computed():
    K = np.array([[10000.0, 0, 5.0], [0, 10000.0, 5.0], [0, 0, 1]])  # rays ~parallel: distance ~ depth
    shape = (10, 10)
    gt = _square(shape, 2, 2, 4, 1000.0)
    scene = gt.copy()
    taus = E.VSD_TAUS
    # identical -> 0; shifted one pixel: intersection 12, union 20, equal depths -> 8 / 20 for every tau
    assert np.allclose(E.vsd(gt, gt, scene, K, 15.0, taus, 100.0), 0.0)
    est = _square(shape, 2, 3, 4, 1000.0)
    assert np.allclose(E.vsd(est, gt, scene, K, 15.0, taus, 100.0), 0.4)
    # 12 mm behind (visible within delta): |d| / diameter = 0.12 -> cost 1 for tau 0.05, 0.10 only
    est = _square(shape, 2, 2, 4, 1012.0)
    assert np.allclose(E.vsd(est, gt, scene, K, 15.0, taus, 100.0), [1, 1] + [0] * 8)
    # 33 mm behind: not visible by its own test, but visible where the GT is (bop_toolkit's visib_est rule)
    est = _square(shape, 2, 2, 4, 1033.0)
    assert np.allclose(E.vsd(est, gt, scene, K, 15.0, taus, 100.0), [1] * 6 + [0] * 4)
    # estimate hidden behind a scene surface outside the GT silhouette: only its visible part counts
    scene2 = scene.copy()
    scene2[2:6, 6:8] = 500.0  # an occluder right of the GT square
    est = _square(shape, 2, 4, 4, 1000.0)  # overlaps GT on columns 4-5, occluded on 6-7
    assert np.allclose(E.vsd(est, gt, scene2, K, 15.0, taus, 100.0), 8 / 16)  # union 16 (GT), inter 8
    # missing scene depth counts as visible (bop19 mode); empty union -> 1
    assert np.allclose(E.vsd(est, gt, np.zeros(shape), K, 15.0, taus, 100.0), 16 / 24)  # inter 8, union 24
    assert np.allclose(E.vsd(np.zeros(shape), np.zeros(shape), scene, K, 15.0, taus, 100.0), 1.0)


def test_match_greedy_by_score_strict_thresholds():
    errs = np.array([[0.3, 0.1], [0.2, 0.05]])
    m = match_greedy(errs, np.array([0.25, 0.15, 0.1, 0.06]))
    assert m[:, 0].tolist() == [1, 0]      # est 0 (best score) takes its lowest error, est 1 the other
    assert m[:, 1].tolist() == [1, -1]
    assert m[:, 2].tolist() == [-1, 1]     # 0.1 is not < 0.1 (strict); est 1 then takes gt 1
    assert m[:, 3].tolist() == [-1, 1]
    assert match_greedy(errs, np.array([0.25]), np.array([True, False]))[:, 0].tolist() == [-1, 0]
    assert match_greedy(np.array([[0.1, 0.1]]), np.array([0.5]))[0, 0] == 0  # tie -> lower gt index
    # per-combination errors (VSD): (n_est, n_gt, n_c)
    e3 = np.array([[[0.1, 0.6]]])
    assert match_greedy(e3, np.array([0.5, 0.5]))[0].tolist() == [0, -1]


def test_top_estimates_and_valid_mask():
    assert top_estimates(np.array([0.2, 0.9, 0.9, 0.5]), 2).tolist() == [1, 2]  # stable among equal scores
    assert top_estimates(np.array([0.2, 0.9]), 0).tolist() == [1, 0]
    assert top_estimates(np.array([0.2, 0.9, 0.9, 0.5]), 1).tolist() == [1]  # the first of the ties
    assert top_estimates(np.array([np.nan, 0.9]), 1).tolist() == [1]  # as the sort orders NaN: last
    v = valid_gt_mask([1, 1, 2, 1], [0.3, 0.9, 0.5, 0.6], {1: 2})
    assert v.tolist() == [False, True, False, True]


def test_eval_imports_without_mujoco():
    import subprocess
    import sys

    code = ("import sys, poseeval, poseeval.scoring, poseeval.cli, poseeval.report; "
            "sys.exit(1 if 'mujoco' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def test_match_greedy_one_gt_as_the_general_loop():
    # one GT takes a shortcut; with a second, invalid GT the general loop runs: the same matches
    rng = np.random.default_rng(3)
    ths = np.linspace(0.1, 0.9, 9)
    for n_est in (1, 2, 5):
        errs = rng.random((n_est, 1, len(ths)))
        errs[rng.random(errs.shape) < 0.1] = np.nan
        general = match_greedy(np.concatenate([errs, np.zeros_like(errs)], axis=1), ths, np.array([True, False]))
        assert match_greedy(errs, ths).tolist() == general.tolist()
        assert (match_greedy(errs, ths, np.array([False])) == -1).all()
