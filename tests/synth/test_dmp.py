"""Cartesian DMP: goal reached, start/goal velocities honoured, imitation, unit and continuous quaternions."""

import numpy as np
import pytest

from posecore.geometry import (
    matrix_to_quat_wxyz,
    quat_conj_wxyz,
    quat_from_rotvec_wxyz,
    quat_make_continuous,
    quat_mul_wxyz,
    quat_to_matrix_wxyz,
    quat_to_rotvec_wxyz,
    random_quat_wxyz,
    rotation_angle,
    se3_exp,
    se3_log,
)
from synth.motion.dmp import CartesianDMP


def _angle(qa, qb):
    return rotation_angle(np.swapaxes(quat_to_matrix_wxyz(qa), -1, -2) @ quat_to_matrix_wxyz(qb))


def test_se3_helpers_roundtrip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = random_quat_wxyz(rng)
        assert np.allclose(matrix_to_quat_wxyz(quat_to_matrix_wxyz(q)), q)
        r = rng.normal(size=3)
        assert np.allclose(quat_to_rotvec_wxyz(quat_from_rotvec_wxyz(r * 0.9)), r * 0.9)
        xi = rng.normal(size=6) * 0.5
        assert np.allclose(se3_log(se3_exp(xi)), xi)
    # w-first Hamilton product composes like matrices
    a, b = random_quat_wxyz(rng), random_quat_wxyz(rng)
    assert np.allclose(quat_to_matrix_wxyz(quat_mul_wxyz(a, b)), quat_to_matrix_wxyz(a) @ quat_to_matrix_wxyz(b))
    q = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [-0.9, 0.1, 0, 0]])
    assert np.all(np.sum(quat_make_continuous(q)[1:] * quat_make_continuous(q)[:-1], axis=1) > 0)


@pytest.fixture
def rollout_case():
    rng = np.random.default_rng(7)
    dmp = CartesianDMP()
    W = dmp.sample_weights(rng, 125.0, 125.0)
    case = dict(p0=np.array([0.0, 0.1, 0.4]), q0=random_quat_wxyz(rng), p_goal=np.array([0.2, -0.1, 0.6]),
                q_goal=-random_quat_wxyz(rng), v0=np.array([0.2, -0.1, 0.05]), omega0=np.array([0.0, 1.0, -0.5]),
                v_goal=np.array([0.0, 0.3, -0.2]), omega_goal=np.array([0.7, 0.0, 0.2]))
    return dmp, W, case


def test_reaches_goal_and_honours_velocities(rollout_case):
    dmp, W, c = rollout_case
    r = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, v0=c["v0"], omega0=c["omega0"],
                    v_goal=c["v_goal"], omega_goal=c["omega_goal"])
    # start state exact
    assert np.allclose(r.p[0], c["p0"], atol=1e-12) and _angle(r.q[0], c["q0"]) < 1e-9
    assert np.allclose(r.v[0], c["v0"], atol=1e-12) and np.allclose(r.omega[0], c["omega0"], atol=1e-12)
    # end state exact (to float precision)
    assert np.allclose(r.p[-1], c["p_goal"], atol=1e-10) and _angle(r.q[-1], c["q_goal"]) < 1e-7
    assert np.allclose(r.v[-1], c["v_goal"], atol=1e-9) and np.allclose(r.omega[-1], c["omega_goal"], atol=1e-9)
    # the raw moving-target DMP already comes close; the correction only fixes a small residual
    assert np.abs(r.residual[0]).max() < 0.03 and np.abs(r.residual[2]).max() < 0.03
    # finite differences of the dense samples agree with the reported velocities (1 ms step -> O(h a))
    h = r.t[1] - r.t[0]
    v_fd = (r.p[2:] - r.p[:-2]) / (2 * h)
    assert np.abs(v_fd - r.v[1:-1]).max() < 0.2
    # near the ends (low acceleration) much tighter: velocity at t=0 and t=T seen in the positions
    assert np.allclose((r.p[-1] - r.p[-11]) / (10 * h), c["v_goal"], atol=0.02)
    rv_end = quat_to_rotvec_wxyz(quat_mul_wxyz(r.q[-1], quat_conj_wxyz(r.q[-11]))) / (10 * h)
    assert np.allclose(rv_end, c["omega_goal"], atol=0.02)
    # at the start the acceleration is large (~100 m/s^2, ~300 rad/s^2): one-step FD is off by h * a; with a
    # 0.1 ms step the positions themselves show the start velocity
    fine = CartesianDMP(dt=1e-4).rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, v0=c["v0"],
                                         omega0=c["omega0"], v_goal=c["v_goal"], omega_goal=c["omega_goal"])
    hf = fine.t[1] - fine.t[0]
    assert np.allclose((fine.p[1] - fine.p[0]) / hf, c["v0"], atol=0.03)
    rv_start = quat_to_rotvec_wxyz(quat_mul_wxyz(fine.q[1], quat_conj_wxyz(fine.q[0]))) / hf
    assert np.allclose(rv_start, c["omega0"], atol=0.05)


def test_quaternions_unit_and_continuous(rollout_case):
    dmp, W, c = rollout_case
    for scale in (1.0, 4.0):  # also with large rotational forcing (full turns)
        Wb = type(W)(W.position, W.orientation * scale)
        r = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, Wb, omega0=c["omega0"])
        assert np.allclose(np.linalg.norm(r.q, axis=1), 1.0, atol=1e-12)
        assert np.min(np.sum(r.q[1:] * r.q[:-1], axis=1)) > 0.99
        assert _angle(r.q[-1], c["q_goal"]) < 1e-7


def test_sampling_at_given_times(rollout_case):
    dmp, W, c = rollout_case
    dense = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W)
    t = np.arange(101) / 100.0  # on the 1 ms grid: identical samples
    s = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, times=t)
    idx = np.rint(t * 1000).astype(int)
    assert np.allclose(s.p, dense.p[idx], atol=1e-9) and np.allclose(s.q, dense.q[idx], atol=1e-9)
    t30 = np.arange(31) / 30.0  # between grid points: linear interpolation of 1 ms samples
    s30 = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, times=t30)
    p_ref = np.stack([np.interp(t30, dense.t, dense.p[:, j]) for j in range(3)], axis=1)
    assert np.allclose(s30.p, p_ref, atol=1e-9)
    assert s30.poses().shape == (31, 4, 4) and s30.body_twists().shape == (31, 6)


def test_zero_weights_without_velocity_is_classical_dmp():
    dmp = CartesianDMP()
    r = dmp.rollout(np.zeros(3), [1, 0, 0, 0], [0.3, 0, 0], quat_from_rotvec_wxyz([0, 0, 1.0]), 1.0)
    assert np.all(np.diff(r.p[:, 0]) >= -1e-12)  # critically damped: monotone approach
    assert np.abs(r.residual).max() < 1e-3


def _demo():
    """A smooth demonstration (1 ms samples): a DMP-free analytic curve."""
    t = np.linspace(0.0, 1.5, 1501)
    s = t / t[-1]
    p = np.stack([0.3 * s**2 * (3 - 2 * s), 0.1 * np.sin(2 * np.pi * s), 0.05 * s + 0.04 * np.sin(np.pi * s)], 1)
    r = np.stack([1.2 * s, 0.4 * np.sin(np.pi * s), -0.3 * s**2], 1)
    q = quat_from_rotvec_wxyz(r)
    return t, p, q


def test_imitation_reproduces_demo_by_dmp():
    rng = np.random.default_rng(11)
    dmp = CartesianDMP()
    W = dmp.sample_weights(rng, 100.0, 100.0)
    demo = dmp.rollout([0, 0, 0], [1, 0, 0, 0], [0.2, 0.1, 0.0], quat_from_rotvec_wxyz([0.5, 0.2, 1.0]), 1.0, W,
                       v0=[0.1, 0, 0], v_goal=[0, 0.2, 0], omega_goal=[0, 0, 0.5], terminal_correction=False)
    W2 = dmp.fit(demo.t, demo.p, demo.q)
    rep = dmp.rollout(demo.p[0], demo.q[0], demo.p[-1], demo.q[-1], 1.0, W2, v0=demo.v[0], omega0=demo.omega[0],
                      v_goal=demo.v[-1], omega_goal=demo.omega[-1])
    assert np.abs(rep.p - demo.p).max() < 1e-3
    assert np.degrees(_angle(rep.q, demo.q)).max() < 0.5


def test_imitation_reproduces_analytic_demo():
    t, p, q = _demo()
    dmp = CartesianDMP(n_basis=30)
    W = dmp.fit(t, p, q)
    v = np.gradient(p, t, axis=0, edge_order=2)
    dq = np.gradient(q, t, axis=0, edge_order=2)
    om = 2.0 * quat_mul_wxyz(dq, quat_conj_wxyz(q))[:, 1:]
    rep = dmp.rollout(p[0], q[0], p[-1], q[-1], t[-1], W, v0=v[0], omega0=om[0], v_goal=v[-1], omega_goal=om[-1],
                      times=t)
    assert np.abs(rep.p - p).max() < 1e-3
    assert np.degrees(_angle(rep.q, q)).max() < 0.5


def test_start_acceleration_is_realised_and_end_acceleration_reported(rollout_case):
    dmp, W, c = rollout_case
    kw = dict(v0=c["v0"], omega0=c["omega0"], v_goal=c["v_goal"], omega_goal=c["omega_goal"])
    a0, wd0 = np.array([1.0, -2.0, 0.5]), np.array([-3.0, 0.0, 2.0])
    plain = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, **kw)
    r = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, a0=a0, omega_dot0=wd0, **kw)
    h = r.t[1] - r.t[0]
    # the plain DMP starts with a kick of tens of m/s^2 (spring to the goal + f(1)); with a0 the path starts at a0
    assert np.linalg.norm((plain.v[1] - plain.v[0]) / h - a0) > 20.0
    def start_rate(x):  # one-sided, second order
        return np.gradient(x[:3], h, axis=0, edge_order=2)[0]

    def end_rate(x):
        return np.gradient(x[-3:], h, axis=0, edge_order=2)[-1]

    assert np.allclose(start_rate(r.v), a0, atol=0.05) and np.allclose(start_rate(r.omega), wd0, atol=0.05)
    # the transient acts over the first blend (20 %) of the segment; its effect then decays (spring-damper)
    assert np.abs(r.p[r.t > 0.8] - plain.p[r.t > 0.8]).max() < 0.1 * np.abs(r.p - plain.p).max()
    assert np.allclose(r.p[0], c["p0"], atol=1e-12) and np.allclose(r.v[0], c["v0"], atol=1e-12)
    assert np.allclose(r.p[-1], c["p_goal"], atol=1e-10) and _angle(r.q[-1], c["q_goal"]) < 1e-7
    assert np.allclose(r.v[-1], c["v_goal"], atol=1e-9) and np.allclose(r.omega[-1], c["omega_goal"], atol=1e-9)
    # reported end accelerations = those of the returned (corrected) path, linear and angular
    for roll in (plain, r):
        assert np.allclose(end_rate(roll.v), roll.a_end, atol=1e-3)
        assert np.allclose(end_rate(roll.omega), roll.omega_dot_end, atol=1e-3)
    # without a0 / omega_dot0 the blend length changes nothing: a plain DMP
    other = dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, blend=0.5, **kw)
    assert np.array_equal(other.p, plain.p) and np.array_equal(other.q, plain.q)
    with pytest.raises(ValueError, match="blend"):
        dmp.rollout(c["p0"], c["q0"], c["p_goal"], c["q_goal"], 1.0, W, blend=0.0)


def test_left_jacobian_rate_matches_finite_differences():
    from posecore.geometry import so3_left_jacobian, so3_left_jacobian_rate

    rng = np.random.default_rng(4)
    for scale in (2.5, 1.0, 0.05, 5e-3):
        r, rd = rng.normal(size=3) * scale, rng.normal(size=3)
        eps = 1e-6
        fd = (so3_left_jacobian(r + eps * rd) - so3_left_jacobian(r - eps * rd)) / (2 * eps) @ rd
        assert np.allclose(so3_left_jacobian_rate(r, rd), fd, atol=1e-7)
    # the small-angle series (below 0.01 rad) joins the closed form
    d, rd = rng.normal(size=3), rng.normal(size=3)
    d /= np.linalg.norm(d)
    below, above = so3_left_jacobian_rate(0.999e-2 * d, rd), so3_left_jacobian_rate(1.001e-2 * d, rd)
    assert np.allclose(below, above, rtol=1e-2, atol=1e-12) and np.allclose(below / 0.999, above / 1.001, rtol=1e-5)
    assert np.allclose(so3_left_jacobian_rate(np.zeros(3), rd), 0.0)


def test_second_order_integration():
    """Halving the internal step cuts the raw rollout's error about four-fold (second order)."""
    rng = np.random.default_rng(3)
    W = CartesianDMP().sample_weights(rng, 125.0, 500.0)
    args = (np.zeros(3), random_quat_wxyz(rng), np.array([0.2, -0.1, 0.3]), random_quat_wxyz(rng), 1.0, W)
    t = np.linspace(0.0, 1.0, 51)
    runs = [CartesianDMP(dt=dt).rollout(*args, times=t, terminal_correction=False) for dt in (2e-3, 1e-3, 1.25e-4)]
    e_p = [np.abs(r.p - runs[-1].p).max() for r in runs[:2]]
    e_q = [_angle(r.q, runs[-1].q).max() for r in runs[:2]]
    assert 3.0 < e_p[0] / e_p[1] < 5.0 and 3.0 < e_q[0] / e_q[1] < 5.0
    assert e_p[1] < 1e-4 and np.degrees(e_q[1]) < 0.02
