"""Our Cartesian DMP against a reference implementation: ``movement_primitives``' CartesianDMP (Ude et al. 2014),
the library the authors generated their trajectories with, in the authors' setting.

The authors drew start and goal in [-1, 1]^3 and weights uniform in +-500 (one draw per trajectory), rolled the
reference out in that unit space, then scaled positions by 0.25 and lifted them by 0.55 m; orientations (uniformly
random) and their weights were not scaled. We roll out directly in the world (``position_scale`` 0.25: start, goal
and position weights times 0.25), so the comparison also checks that scaling claim. Both share the formulation
(forcing ``x sum w psi / sum psi``, bases, canonical ``alpha_x = ln 100``, ``2 log(g conj q)`` the short way), so
the weights map one to one. The reference ignores boundary velocities: they are zero here; our own test of
non-zero boundary velocities is in test_dmp.py.

Its integrator evaluates the forcing one step late (RK4 positions, Euler quaternions): an O(h) error of ~2 mm and
~0.5 deg at 1 ms on 1 s segments, so it runs at 0.25 ms there (ours, second order, stays at its 1 ms default).
"""

import numpy as np
import pytest

reference = pytest.importorskip(
    "movement_primitives.dmp", reason="movement_primitives (test-only dependency in requirements.lock) not installed")

from posecore.geometry import quat_to_matrix_wxyz, random_quat_wxyz, rotation_angle  # noqa: E402
from synth.motion.dmp import CartesianDMP  # noqa: E402

SCALE, LIFT = 0.25, np.array([0.0, 0.0, 0.55])  # the authors' unit space -> world
N_SAMPLES = 200  # the authors sampled 201 poses per segment


def _reference_rollout(duration: float, int_dt: float, p0, q0, g, qg, weights) -> tuple[np.ndarray, np.ndarray]:
    """The reference's open-loop rollout in unit space at ``N_SAMPLES + 1`` evenly spaced times: (t, y (n, 7))."""
    steps = round(duration / N_SAMPLES / int_dt)
    h = duration / N_SAMPLES / steps  # its RK4 step is its output step: integrate finely, keep every steps-th
    dmp = reference.CartesianDMP(execution_time=duration, dt=h, int_dt=h)
    dmp.configure(start_y=np.r_[p0, q0], goal_y=np.r_[g, qg])
    dmp.set_weights(np.concatenate([weights.position.ravel(), weights.orientation.ravel()]))
    t, y = dmp.open_loop()
    return t[: N_SAMPLES * steps + 1 : steps], y[: N_SAMPLES * steps + 1 : steps]


def test_bases_and_canonical_system_are_the_reference_ones():
    ours = CartesianDMP(n_basis=10)
    ref = reference.CartesianDMP(execution_time=1.0, n_weights_per_dim=10)
    assert np.allclose(ours.centres, ref.forcing_term_pos.centers, rtol=1e-12)
    assert np.allclose(ours.widths, ref.forcing_term_pos.widths, rtol=1e-12)
    assert np.isclose(ours.alpha_x, ref.forcing_term_pos.alpha_z)
    x = ours.phase(np.linspace(0.0, 1.0, 7))
    w = np.random.default_rng(0).uniform(-500, 500, (1, 10))
    ref.forcing_term_pos.weights_[:] = np.repeat(w, 3, axis=0)
    assert np.allclose(ours.basis_matrix(x) @ w[0], ref.forcing_term_pos.forcing_term(x)[0], rtol=1e-10)


@pytest.mark.parametrize(("duration", "int_dt"), [(1.0, 2.5e-4), (200.0 / 30.0, 1e-3)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_path_matches_reference(duration, int_dt, seed):
    rng = np.random.default_rng(seed)
    ours = CartesianDMP()  # n_basis 10, alpha 25, beta 6.25: the authors' and the reference's defaults
    W = ours.sample_weights(rng, 500.0, 500.0)
    p0, g = rng.uniform(-1.0, 1.0, 3), rng.uniform(-1.0, 1.0, 3)
    q0, qg = random_quat_wxyz(rng), random_quat_wxyz(rng)
    t, y = _reference_rollout(duration, int_dt, p0, q0, g, qg, W)
    W_world = type(W)(W.position * SCALE, W.orientation)
    r = ours.rollout(SCALE * p0 + LIFT, q0, SCALE * g + LIFT, qg, duration, W_world, times=t,
                     terminal_correction=False)
    p_ref = SCALE * y[:, :3] + LIFT
    assert np.ptp(p_ref, axis=0).max() > 0.1  # non-trivial motion: decimetres, and large turns
    dist = np.linalg.norm(r.p - p_ref, axis=1)
    angle = np.degrees(rotation_angle(np.swapaxes(quat_to_matrix_wxyz(r.q), -1, -2) @ quat_to_matrix_wxyz(y[:, 3:])))
    assert np.degrees(rotation_angle(quat_to_matrix_wxyz(q0).T @ quat_to_matrix_wxyz(y[-1, 3:]))) > 30.0
    # measured: <= 0.6 mm and 0.13 deg (1 s), <= 0.35 mm and 0.08 deg (200/30 s); the issue asks 5 mm, 0.5 deg
    assert dist.max() < 2e-3
    assert angle.max() < 0.25
