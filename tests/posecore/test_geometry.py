"""posecore.geometry: every hand-written kernel against scipy or pinocchio (1e-12), conventions, checks, hulls."""

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from posecore import geometry as g

TOL = 1e-12
# The written-out closed forms of J_l and V (``(1 - cos th) / th^2``, ``(th - sin th) / th^3``) cancel between their
# series thresholds and ~1e-3 rad: measured errors there are <= 4.4e-11 (se3_exp, J_l; 1e-6..1e-4 rad) and
# <= 3.9e-9 (se3_exp_batch, 1e-8..1e-6 rad), both for translations of 1 m (so ~1e-12 m at the predict's millisecond
# steps). They are kept bit-for-bit (dataset bytes and tracker numbers depend on them), so that band has its own,
# measured bound; everywhere else the kernels agree with the libraries to TOL.
BAND = (1e-8, 1e-3)


def _tol(r: np.ndarray, band_tol: float) -> float:
    return band_tol if BAND[0] <= np.linalg.norm(r) <= BAND[1] else TOL


def _rotvecs(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    """Random rotation vectors at all angles in (0, pi), plus tiny ones where the series branches apply."""
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.concatenate([rng.uniform(0.0, math.pi - 1e-3, n - 40), 10.0 ** rng.uniform(-12, -4, 40)])
    return axis * angle[:, None]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_skew_is_the_cross_product_batched(rng):
    w, x = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    assert np.array_equal(np.einsum("nij,nj->ni", g.skew(w), x), np.cross(w, x))
    assert g.skew(w[0]).shape == (3, 3)


def test_so3_exp_matches_scipy(rng):
    for r in _rotvecs(rng):
        assert np.abs(g.so3_exp(r) - Rotation.from_rotvec(r).as_matrix()).max() < TOL


def test_so3_log_batch_matches_scipy_and_keeps_the_angle_near_pi(rng):
    R = Rotation.from_rotvec(_rotvecs(rng)).as_matrix().reshape(10, 20, 3, 3)
    assert np.abs(g.so3_log_batch(R) - g.so3_log(R)).max() < TOL
    assert g.so3_log(R).shape == (10, 20, 3)
    axis = rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    near_pi = Rotation.from_rotvec(axis * (math.pi - 1e-8)).as_matrix()
    assert np.abs(np.linalg.norm(g.so3_log_batch(near_pi), axis=1) - (math.pi - 1e-8)).max() < 1e-7
    at_pi = g.so3_log_batch(np.diag([1.0, -1.0, -1.0])[None])  # no axis in the skew part: scipy's is taken
    assert np.allclose(np.abs(at_pi[0]), [math.pi, 0.0, 0.0])


def test_left_jacobian_and_its_batch_apply_match_pinocchio(rng):
    R = _rotvecs(rng, 100)
    d = rng.normal(size=R.shape)
    J_rows = []
    for r in R:
        J = g.so3_left_jacobian(r)
        # pinocchio's Jexp3 is the right Jacobian J_r(r) = J_l(-r) = J_l(r)^T
        assert np.abs(J - pin.Jexp3(r).T).max() < _tol(r, 5e-11)
        J_rows.append(J)
    assert np.abs(g.so3_left_jacobian_apply(R, d) - np.einsum("nij,nj->ni", np.stack(J_rows), d)).max() < TOL


def test_se3_exp_its_batch_and_log_match_pinocchio(rng):
    w = _rotvecs(rng, 100)
    xi = np.concatenate([w, rng.normal(size=w.shape)], axis=1)  # [omega; v]
    ref = np.stack([pin.exp6(np.r_[x[3:], x[:3]]).homogeneous for x in xi])  # pinocchio's Motion is [v; omega]
    batch = g.se3_exp_batch(xi)
    for x, T, B in zip(xi, ref, batch, strict=True):
        assert np.abs(g.se3_exp(x) - T).max() < _tol(x[:3], 2e-10)  # |v| up to ~3 m here
        assert np.abs(B - T).max() < _tol(x[:3], 2e-8)
    for x, T in zip(xi, ref, strict=True):
        log = pin.log6(pin.SE3(T[:3, :3], T[:3, 3])).vector
        assert np.abs(g.se3_log(T) - np.r_[log[3:], log[:3]]).max() < 1e-10  # pi - 1e-3 costs two digits here
        assert np.abs(g.se3_log(T) - x).max() < 1e-9


def test_adjoint_moves_twists_between_frames(rng):
    T = g.se3_exp(rng.normal(size=6))
    xi = rng.normal(size=6) * 0.3
    lhs = T @ g.se3_exp(xi) @ g.invert(T)
    assert np.abs(lhs - g.se3_exp(g.adjoint(T) @ xi)).max() < TOL
    A = pin.SE3(T[:3, :3], T[:3, 3]).action  # [v; omega] order
    P = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])
    assert np.abs(g.adjoint(T) - P @ A @ P).max() < TOL
    assert np.abs(g.invert(T) - np.linalg.inv(T)).max() < TOL


def _quats_wxyz(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    return g.quat_xyzw_to_wxyz(Rotation.from_rotvec(_rotvecs(rng, n)).as_quat())


def test_quaternion_order_conversions_match_scipys_scalar_first(rng):
    q = _quats_wxyz(rng)
    scipy_xyzw = Rotation.from_quat(q, scalar_first=True).as_quat(canonical=False)
    assert np.abs(g.quat_wxyz_to_xyzw(q) - scipy_xyzw).max() < TOL
    assert np.array_equal(g.quat_xyzw_to_wxyz(g.quat_wxyz_to_xyzw(q)), q)
    assert np.array_equal(g.quat_wxyz_to_xyzw(np.array([1.0, 2.0, 3.0, 4.0])), [2.0, 3.0, 4.0, 1.0])


def test_quaternion_kernels_match_scipy(rng):
    a, b = _quats_wxyz(rng), _quats_wxyz(rng)[::-1]
    ra, rb = Rotation.from_quat(a, scalar_first=True), Rotation.from_quat(b, scalar_first=True)
    prod = (ra * rb).as_quat(canonical=False, scalar_first=True)
    assert np.abs(g.quat_mul_wxyz(a, b) - prod).max() < TOL
    assert np.abs(g.quat_to_matrix_wxyz(a) - ra.as_matrix()).max() < TOL
    assert np.abs(g.matrix_to_quat_wxyz(ra.as_matrix()) - ra.as_quat(canonical=True, scalar_first=True)).max() < TOL
    assert np.abs(g.quat_to_rotvec_wxyz(a) - ra.as_rotvec()).max() < TOL  # w >= 0 here: the short way
    r = ra.as_rotvec()
    assert np.abs(g.quat_from_rotvec_wxyz(r) - Rotation.from_rotvec(r).as_quat(scalar_first=True)).max() < TOL
    assert np.abs(g.quat_exp_wxyz(g.quat_log_wxyz(a)) - a).max() < TOL
    assert np.abs(g.quat_mul_wxyz(a, g.quat_conj_wxyz(a)) - [1.0, 0.0, 0.0, 0.0]).max() < TOL
    p, q = g.pq_wxyz_from_pose(g.pose_from_pq_wxyz(r, a))
    assert np.abs(p - r).max() < TOL and np.abs(np.abs(np.sum(q * a, axis=1)) - 1.0).max() < TOL


def test_matrix_to_quat_handles_every_branch():
    cases = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    q = g.matrix_to_quat_wxyz(np.stack(cases))
    assert np.array_equal(q, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert g.matrix_to_quat_wxyz(np.eye(3)).shape == (4,)


def test_scalar_quaternion_kernels_match_the_array_ones(rng):
    a, b = _quats_wxyz(rng), _quats_wxyz(rng)[::-1]
    want = g.quat_to_rotvec_wxyz(g.quat_shortest(g.quat_mul_wxyz(a, g.quat_conj_wxyz(b)), [1.0, 0.0, 0.0, 0.0]))
    got = np.array([g.quat_rotvec_between_wxyz(x.tolist(), y.tolist()) for x, y in zip(a, b, strict=True)])
    assert np.abs(got - want).max() < TOL
    v = 0.5 * _rotvecs(rng)
    want = g.quat_normalize(g.quat_mul_wxyz(g.quat_exp_wxyz(v), a))
    got = np.array([g.quat_step_wxyz(x.tolist(), y.tolist()) for x, y in zip(a, v, strict=True)])
    assert np.abs(got - want).max() < TOL
    ref = (Rotation.from_rotvec(2.0 * v) * Rotation.from_quat(a, scalar_first=True)).as_quat(scalar_first=True)
    assert np.abs(np.abs(np.sum(got * ref, axis=1)) - 1.0).max() < TOL


def test_rotation_angles_match_scipy(rng):
    Ra = Rotation.from_rotvec(_rotvecs(rng))
    Rb = Rotation.from_rotvec(_rotvecs(rng)[::-1])
    want = (Ra.inv() * Rb).magnitude()
    A, B = Ra.as_matrix(), Rb.as_matrix()
    assert np.abs(g.rotation_angle(np.swapaxes(A, 1, 2) @ B) - want).max() < 1e-7  # arccos of the trace near 0
    assert max(abs(g.relative_rotation_angle(x, y) - w) for x, y, w in zip(A, B, want, strict=True)) < 1e-7
    big = (want > 0.1) & (want < 3.0)  # arccos is ill-conditioned at both ends
    assert np.abs(g.rotation_angle(np.swapaxes(A, 1, 2) @ B)[big] - want[big]).max() < TOL


def test_is_rotation_uses_its_tolerance_and_rejects_reflections():
    R = g.so3_exp(np.array([0.3, -0.2, 1.0]))
    assert g.is_rotation(R) and g.rotation_error(R) < 1e-14
    off = R * (1.0 + 5e-4)
    assert g.is_rotation(off, tol=2e-3) and not g.is_rotation(off, tol=1e-4)
    assert not g.is_rotation(-R)  # det -1
    assert not g.is_rotation(np.full((3, 3), np.nan)) and not g.is_rotation(np.eye(4))
    assert np.abs(g.nearest_rotation(off) - R).max() < TOL
    assert np.abs(g.nearest_rotation(off) - Rotation.from_matrix(off).as_matrix()).max() < TOL


def test_convex_hull_points_keeps_the_corners_and_all_points_of_flat_sets(rng):
    cube = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    inside = rng.uniform(0.1, 0.9, size=(50, 3))
    hull = g.convex_hull_points(np.concatenate([inside, cube]))
    assert sorted(map(tuple, hull)) == sorted(map(tuple, cube))
    flat = np.c_[rng.normal(size=(20, 2)), np.zeros(20)]
    assert np.array_equal(g.convex_hull_points(flat), flat)
    assert np.array_equal(g.convex_hull_points(cube[:3]), cube[:3])
    with pytest.raises(ValueError):  # bad input is an error, not "no hull"
        g.convex_hull_points(np.r_[cube, [[np.nan, 0.0, 0.0]]])
