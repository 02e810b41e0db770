"""Cartesian dynamic movement primitives (position + unit quaternion), after Ude et al. 2014, with start and goal
velocities that are honoured, and an optional start acceleration for C2 junctions between segments.

Equations (docs/reference-facts.md section 6), canonical time ``tau`` = the segment duration ``T`` (s):

- canonical system ``tau x' = -alpha_x x``, ``x(0) = 1``; ``alpha_x = ln(100)`` so that ``x(T) = 0.01``;
- forcing ``f(x) = (sum_i w_i psi_i(x) / sum_i psi_i(x)) x``, Gaussian bases ``psi_i = exp(-h_i (x - c_i)^2)`` with
  centres ``c_i = exp(-alpha_x linspace(0, 1, n))`` (evenly spaced in time) and ``h_i = -ln(0.8) / (c_{i+1} - c_i)^2``
  (each basis is 0.8 of its peak at the next centre; ``h_n = h_{n-1}``);
- position ``tau z' = alpha_z (beta_z (g_m - y) + tau v_g - z) + f_p(x)``, ``tau y' = z``;
- orientation ``tau eta' = alpha_z (beta_z 2 log(g_m^q * conj(q)) + tau omega_g - eta) + f_o(x)``,
  ``tau q' = 0.5 eta * q`` (Hamilton product, w-first; ``eta / tau`` is the *world-frame* angular velocity); the
  goal error ``2 log(.)`` is the rotation vector of angle <= pi (the short way).

With zero boundary velocities (and no ``a0``), this is the formulation of the ``movement_primitives`` package's
CartesianDMP, the library the authors generated their data with: same bases, widths, phase, forcing normalisation
and error convention, so weights map one to one (tests/synth/test_dmp_reference.py: within 0.6 mm and 0.13 deg of
it in the authors' setting). Scaling a trajectory by ``s`` is the same as scaling start, goal, velocities and
position weights by ``s``.

**Velocities.** The start velocity is an initial condition: ``z(0) = tau v0``, ``eta(0) = tau omega0``, so the
rollout starts with exactly ``v0``, ``omega0``. For the goal velocity we use the *moving-target* DMP (Kober et al.
2010; Muelling et al. 2013): the attractor ``g_m(t) = g + v_g (t - T)`` (orientation:
``g_m^q(t) = Exp(omega_g (t - T)) * g``) moves with the goal velocity and passes the goal at ``t = T``; the
``tau v_g`` / ``tau omega_g`` feed-forward terms make the error ``y - g_m`` obey the classical DMP, so the system
converges onto the moving target. With ``v_g = omega_g = 0`` this is the classical Ude et al. DMP.

**Start acceleration.** At ``t = 0`` a DMP accelerates by ``(alpha_z (beta_z (g_m - y0) + ...) + f(1)) / tau^2``:
tens of m/s^2 on 1 s segments, a step wherever a segment follows another. Given ``a0`` (``omega_dot0``), the
forcing gets a transient ``b(s) = B (1 - 3 u^2 + 2 u^3)``, ``u = s / blend`` (zero for ``u >= 1``), with ``B`` the
difference between ``tau^2 a0`` and that start value, so the rollout starts with exactly ``a0`` and blends into its
own forcing over the first ``blend`` of the segment (the state converges back onto the plain DMP's afterwards, the
terminal correction takes what is left). This reshapes the segment, as the plain DMP does much of its forcing in
that first part: with the paper's weights (object_paths) the segment departs from the plain rollout by ~0.3 m and
~80 deg at ``blend`` 0.2 (median over segments of the largest difference; ~0.17 m and ~40 deg at 0.1), mostly by
skipping the plain rollout's early excursion, and 30 fps speeds drop by 5-13 %.

A DMP only converges asymptotically, and ``f(x(T)) = 0.01 * w`` is not zero, so the raw rollout misses the goal
state at ``T`` by a small residual (``DmpRollout.residual``; typically < 1e-2 of the forcing scale / (alpha beta)).
With ``terminal_correction=True`` (default) a quintic correction ``c(s)``, ``s = t / T``, with
``c = c' = c'' = 0`` at ``s = 0`` and ``c(1) = residual``, ``c'(1) = velocity residual``, ``c''(1) = 0``, is added
(position: ``y + c``; orientation: ``Exp(c_r) * q``). Guarantees of the corrected rollout:

- start pose, linear and angular velocity: exactly ``p0, q0, v0, omega0`` (the correction and its derivative vanish
  at ``t = 0``), and the linear / angular acceleration ``a0`` / ``omega_dot0`` where given (``c'' = 0`` there);
- end pose and velocity: exactly ``g``, ``q_goal`` (up to the quaternion's sign, which stays continuous along the
  trajectory), ``v_goal``, ``omega_goal``, to floating-point precision; the end accelerations are reported
  (``a_end``, ``omega_dot_end``: those of the corrected curve) for the next segment's ``a0``;
- reported velocities are the analytic ones of the corrected curve; finite differences of the sampled poses agree
  with them to O(dt) of the internal step (1 ms) plus the sampling step's own FD error.

Integration: velocity Verlet with step ``<= dt`` (default 1 ms, the segment split evenly; second order, damping
implicit in the closing half kick) and the quaternion exponential update ``q <- Exp(h eta / tau) * q`` (unit and
continuous: no sign flips). Samples at arbitrary times in ``[0, T]`` interpolate the dense states (linear /
normalised linear for quaternions), then apply the correction. The goal quaternion's sign is chosen in the
hemisphere of ``q0`` (the goal error takes the short way whatever the sign).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from posecore.geometry import (
    pose_from_pq_wxyz,
    quat_conj_wxyz,
    quat_exp_wxyz,
    quat_from_rotvec_wxyz,
    quat_make_continuous,
    quat_mul_wxyz,
    quat_normalize,
    quat_rotvec_between_wxyz,
    quat_shortest,
    quat_step_wxyz,
    quat_to_matrix_wxyz,
    quat_to_rotvec_wxyz,
    so3_exp,
    so3_left_jacobian,
    so3_left_jacobian_apply,
    so3_left_jacobian_rate,
)

ALPHA_X_DEFAULT = math.log(100.0)  # x(T) = 0.01
BASIS_OVERLAP = 0.8  # psi_i(c_{i+1}) = 0.8 psi_i(c_i)
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class DmpWeights:
    """Forcing-term weights, one row per dimension: ``position`` (3, n_basis) for x, y, z (m-scale units of
    ``tau^2 * acceleration``), ``orientation`` (3, n_basis) for the world-frame rotation axes (rad-scale)."""

    position: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True)
class DmpRollout:
    """A sampled DMP trajectory. ``t`` (n,) s from the segment start; ``p`` (n, 3) m and ``q`` (n, 4) w-first, the
    pose of the moving frame in the world (``T_wo``); ``v`` (n, 3) m/s and ``omega`` (n, 3) rad/s, linear and angular
    velocity in the **world** frame. ``residual`` = ``[dp, dv, dr, domega]`` (4, 3): the raw rollout's miss of the
    goal state at ``T`` before the terminal correction (zeros are not implied when the correction is off).
    ``a_end`` (3,) m/s^2 and ``omega_dot_end`` (3,) rad/s^2: the world-frame linear and angular acceleration of the
    returned trajectory at ``t = T`` (what a following segment starts with for a C2 junction)."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    residual: np.ndarray
    a_end: np.ndarray
    omega_dot_end: np.ndarray

    def poses(self) -> np.ndarray:
        """``T_wo`` (n, 4, 4)."""
        return pose_from_pq_wxyz(self.p, self.q)

    def body_twists(self) -> np.ndarray:
        """Body-frame twists (n, 6) ``[omega_b; v_b]`` with ``omega_b = R^T omega``, ``v_b = R^T v``, so that
        ``T(t + dt) ~= T(t) @ se3_exp(twist * dt)``."""
        R = quat_to_matrix_wxyz(self.q)
        return np.concatenate([np.einsum("nji,nj->ni", R, self.omega), np.einsum("nji,nj->ni", R, self.v)], axis=1)


def _quintic(s: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c(s)`` and ``dc/ds`` of the quintic with c = c' = c'' = 0 at 0, c(1) = a, c'(1) = b, c''(1) = 0.
    ``s`` (n,), ``a``, ``b`` (3,) -> (n, 3) each."""
    c3, c4, c5 = 10 * a - 4 * b, -15 * a + 7 * b, 6 * a - 3 * b
    s = s[:, None]
    return c3 * s**3 + c4 * s**4 + c5 * s**5, 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4


class CartesianDMP:
    """Cartesian DMP (see the module docstring for the equations and guarantees).

    ``n_basis`` Gaussian bases per dimension, gains ``alpha_z``, ``beta_z`` (default ``alpha_z / 4``: critically
    damped), canonical decay ``alpha_x`` (default ``ln 100``: ``x(T) = 0.01``), internal step ``dt`` (s)."""

    def __init__(self, n_basis: int = 10, alpha_z: float = 25.0, beta_z: float | None = None,
                 alpha_x: float = ALPHA_X_DEFAULT, dt: float = 1e-3) -> None:
        if n_basis < 2:
            raise ValueError("n_basis must be >= 2")
        self.n_basis = int(n_basis)
        self.alpha_z = float(alpha_z)
        self.beta_z = float(alpha_z / 4.0 if beta_z is None else beta_z)
        self.alpha_x = float(alpha_x)
        self.dt = float(dt)
        self.centres = np.exp(-self.alpha_x * np.linspace(0.0, 1.0, self.n_basis))
        # each Gaussian falls to BASIS_OVERLAP at its neighbour's centre (as movement_primitives' ForcingTerm)
        d = np.diff(self.centres)
        h = -math.log(BASIS_OVERLAP) / d**2
        self.widths = np.concatenate([h, h[-1:]])

    # -- forcing term ------------------------------------------------------------------------------------------
    def phase(self, s: np.ndarray) -> np.ndarray:
        """Canonical variable ``x`` at normalised times ``s = t / tau`` (exact solution ``exp(-alpha_x s)``)."""
        return np.exp(-self.alpha_x * np.asarray(s, float))

    def basis_matrix(self, x: np.ndarray) -> np.ndarray:
        """(n, n_basis): ``psi_i(x) x / sum_j psi_j(x)``, so that ``f(x) = basis_matrix(x) @ w``."""
        x = np.asarray(x, float)[:, None]
        psi = np.exp(-self.widths * (x - self.centres) ** 2)
        return psi * x / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)

    def sample_weights(self, rng: np.random.Generator, position_scale: float = 500.0,
                       orientation_scale: float = 500.0) -> DmpWeights:
        """Weights uniform in ``+-position_scale`` / ``+-orientation_scale``, drawn from ``rng``."""
        return DmpWeights(rng.uniform(-1.0, 1.0, (3, self.n_basis)) * position_scale,
                          rng.uniform(-1.0, 1.0, (3, self.n_basis)) * orientation_scale)

    def zero_weights(self) -> DmpWeights:
        return DmpWeights(np.zeros((3, self.n_basis)), np.zeros((3, self.n_basis)))

    # -- imitation ---------------------------------------------------------------------------------------------
    def fit(self, t: np.ndarray, p: np.ndarray, q: np.ndarray, ridge: float = 1e-9) -> DmpWeights:
        """Weights that make the rollout from the demonstration's start state to its end state reproduce it.

        ``t`` (n,) s (increasing; ``tau = t[-1] - t[0]``), ``p`` (n, 3) m, ``q`` (n, 4) w-first (signs made
        continuous here). Velocities and accelerations come from second-order finite differences (sample the demo
        densely, ~1-5 ms); the world angular velocity is ``omega = 2 q' conj(q)``. The forcing targets implied by
        the moving-target transformation systems are regressed on the normalised bases by ridge-regularised least
        squares (one global fit per dimension)."""
        t = np.asarray(t, float)
        p = np.asarray(p, float)
        q = quat_make_continuous(quat_normalize(q))
        s = t - t[0]
        tau = s[-1]
        v = np.gradient(p, s, axis=0, edge_order=2)
        acc = np.gradient(v, s, axis=0, edge_order=2)
        dq = np.gradient(q, s, axis=0, edge_order=2)
        omega = 2.0 * quat_mul_wxyz(dq, quat_conj_wxyz(q))[:, 1:]
        domega = np.gradient(omega, s, axis=0, edge_order=2)
        a, b = self.alpha_z, self.beta_z
        g, vg = p[-1], v[-1]
        gm = g + np.outer(s - tau, vg)
        f_p = tau**2 * acc - a * (b * (gm - p) + tau * vg - tau * v)
        gq, wg = q[-1], omega[-1]
        gqm = quat_mul_wxyz(quat_exp_wxyz(0.5 * np.outer(s - tau, wg)), gq)
        # the short way, as the rollout
        err = quat_to_rotvec_wxyz(quat_shortest(quat_mul_wxyz(gqm, quat_conj_wxyz(q)), _IDENTITY))
        f_o = tau**2 * domega - a * (b * err + tau * wg - tau * omega)
        Phi = self.basis_matrix(self.phase(s / tau))
        A = Phi.T @ Phi + ridge * np.trace(Phi.T @ Phi) * np.eye(self.n_basis)
        W = np.linalg.solve(A, Phi.T @ np.concatenate([f_p, f_o], axis=1))
        return DmpWeights(W[:, :3].T.copy(), W[:, 3:].T.copy())

    # -- rollout -----------------------------------------------------------------------------------------------
    def rollout(self, p0: np.ndarray, q0: np.ndarray, p_goal: np.ndarray, q_goal: np.ndarray, duration: float,
                weights: DmpWeights | None = None, v0: np.ndarray | None = None, omega0: np.ndarray | None = None,
                v_goal: np.ndarray | None = None, omega_goal: np.ndarray | None = None,
                times: np.ndarray | None = None, terminal_correction: bool = True, a0: np.ndarray | None = None,
                omega_dot0: np.ndarray | None = None, blend: float = 0.2) -> DmpRollout:
        """Integrate from ``(p0, q0, v0, omega0)`` to ``(p_goal, q_goal, v_goal, omega_goal)`` over ``duration`` s.

        Positions m, quaternions w-first (``q_goal``'s sign is replaced by the one nearest ``q0``), velocities in the
        world frame (m/s, rad/s; default zero). ``times`` (s from the start, within ``[0, duration]``; default the
        dense internal grid) are the sample times of the returned :class:`DmpRollout`.

        ``a0`` (m/s^2) / ``omega_dot0`` (rad/s^2), world frame: the linear / angular acceleration the rollout must
        start with (e.g. the previous segment's ``a_end`` / ``omega_dot_end``, for a C2 junction). Each is realised
        by a transient added to that forcing term over the first ``blend`` of the segment (module docstring); left
        out (default), the rollout is the plain DMP."""
        zero = np.zeros(3)
        p0 = np.asarray(p0, float)
        g = np.asarray(p_goal, float)
        q0 = quat_normalize(q0)
        gq = quat_shortest(quat_normalize(q_goal), q0)
        v0 = zero if v0 is None else np.asarray(v0, float)
        w0 = zero if omega0 is None else np.asarray(omega0, float)
        vg = zero if v_goal is None else np.asarray(v_goal, float)
        wg = zero if omega_goal is None else np.asarray(omega_goal, float)
        W = self.zero_weights() if weights is None else weights
        T = float(duration)
        if T <= 0:
            raise ValueError("duration must be positive")
        if not 0.0 < blend <= 1.0:
            raise ValueError(f"blend must be in (0, 1], got {blend}")
        n = max(1, math.ceil(T / self.dt - 1e-9))
        h = T / n
        sgrid = np.arange(n + 1) / n
        Phi = self.basis_matrix(self.phase(sgrid))
        f_p = Phi @ np.asarray(W.position, float).T
        f_o = Phi @ np.asarray(W.orientation, float).T
        tg = sgrid * T - T
        gm = g + np.outer(tg, vg)
        gqm = quat_mul_wxyz(quat_exp_wxyz(0.5 * np.outer(tg, wg)), gq)
        a, b = self.alpha_z, self.beta_z
        if a0 is not None or omega_dot0 is not None:
            u = sgrid / blend
            fade = np.where(u < 1.0, 1.0 - u * u * (3.0 - 2.0 * u), 0.0)[:, None]  # 1 -> 0, C1, flat at both ends
            if a0 is not None:  # tau^2 a0 minus what the plain DMP would start with
                f_p = f_p + fade * (T * T * np.asarray(a0, float) - (a * (b * (gm[0] - p0) + T * vg - T * v0) + f_p[0]))
            if omega_dot0 is not None:
                err0 = quat_to_rotvec_wxyz(quat_shortest(quat_mul_wxyz(gqm[0], quat_conj_wxyz(q0)), _IDENTITY))
                f_o = f_o + fade * (T * T * np.asarray(omega_dot0, float) - (a * (b * err0 + T * wg - T * w0) + f_o[0]))
        P, Q, V, Om, Ap, Ao = self._integrate(p0, q0, T * v0, T * w0, gm, gqm, T * vg, T * wg, f_p, f_o, h / T)
        V /= T
        Om /= T

        # terminal residuals of the raw rollout
        dp = g - P[-1]
        dv = vg - V[-1]
        r_T = quat_to_rotvec_wxyz(quat_shortest(quat_mul_wxyz(gq, quat_conj_wxyz(Q[-1])), _IDENTITY))
        R_T = so3_exp(r_T)
        dr_dot = np.linalg.solve(so3_left_jacobian(r_T), wg - R_T @ Om[-1])
        residual = np.stack([dp, dv, r_T, wg - Om[-1]])
        # end accelerations (world): the correction has c'' = 0 at s = 1, so it adds none linearly; rotated by
        # Exp(c_r) with c_r' != 0 it adds d/dt [J_l(c_r) c_r' + Exp(c_r) omega] at c_r'' = 0
        a_end = Ap / T**2
        wd_raw = Ao / T**2
        if terminal_correction:
            w_r = so3_left_jacobian(r_T) @ dr_dot
            wd_end = so3_left_jacobian_rate(r_T, dr_dot) + np.cross(w_r, R_T @ Om[-1]) + R_T @ wd_raw
        else:
            wd_end = wd_raw

        ts, Ps, Qs, Vs, Os = _sample(P, Q, V, Om, sgrid, T, times)
        if terminal_correction:
            Ps, Qs, Vs, Os = _corrected(ts / T, T, Ps, Qs, Vs, Os, dp, dv, r_T, dr_dot)
        return DmpRollout(ts, Ps, Qs, Vs, Os, residual, a_end, wd_end)

    def _integrate(self, y, q, z, eta, gm, gqm, zg, etag, f_p, f_o, hs):
        """Velocity Verlet on the dense grid (``hs = h / tau``): half kick, drift, half kick with the damping taken
        implicitly (trapezoidal), second order at one goal-error evaluation per step. Returns p, q, z, eta
        (n+1 rows each) and the final scaled accelerations ``tau dz/dt``, ``tau deta/dt`` (3,)."""
        a, b = self.alpha_z, self.beta_z
        n = len(f_p) - 1
        ab = a * b
        half = 0.5 * hs
        damp = 1.0 / (1.0 + half * a)
        rotvec_between, step = quat_rotvec_between_wxyz, quat_step_wxyz  # locals: looked up once
        gm, gqm, f_p, f_o = gm.tolist(), gqm.tolist(), f_p.tolist(), f_o.tolist()
        # scalars, unrolled over x, y, z: this loop is the generator's DMP cost
        y0, y1, y2 = (float(c) for c in y)
        z0, z1, z2 = (float(c) for c in z)
        e0, e1, e2 = (float(c) for c in eta)
        q = tuple(float(c) for c in q)
        zg0, zg1, zg2 = (a * float(c) for c in zg)
        eg0, eg1, eg2 = (a * float(c) for c in etag)

        # accelerations = pull - a * velocity, pull = a (b (g - y) + velocity feed-forward) + f
        g, fp, fo = gm[0], f_p[0], f_o[0]
        r0, r1, r2 = rotvec_between(gqm[0], q)  # goal error 2 log(gqm_k * conj(q)), short way
        ap0 = ab * (g[0] - y0) + zg0 + fp[0] - a * z0
        ap1 = ab * (g[1] - y1) + zg1 + fp[1] - a * z1
        ap2 = ab * (g[2] - y2) + zg2 + fp[2] - a * z2
        ao0 = ab * r0 + eg0 + fo[0] - a * e0
        ao1 = ab * r1 + eg1 + fo[1] - a * e1
        ao2 = ab * r2 + eg2 + fo[2] - a * e2
        rows = [(y0, y1, y2, *q, z0, z1, z2, e0, e1, e2)]
        for k in range(1, n + 1):
            # half kick, drift
            z0 += half * ap0
            z1 += half * ap1
            z2 += half * ap2
            y0 += hs * z0
            y1 += hs * z1
            y2 += hs * z2
            e0 += half * ao0
            e1 += half * ao1
            e2 += half * ao2
            # q <- Exp(hs * eta_half) * q  (quaternion of the rotation vector hs * eta_half)
            q = step(q, (half * e0, half * e1, half * e2))
            # closing half kick, damping implicit: v_k+1 = (v_half + half pull) / (1 + half a)
            g, fp, fo = gm[k], f_p[k], f_o[k]
            r0, r1, r2 = rotvec_between(gqm[k], q)
            p0, p1, p2 = ab * (g[0] - y0) + zg0 + fp[0], ab * (g[1] - y1) + zg1 + fp[1], ab * (g[2] - y2) + zg2 + fp[2]
            o0, o1, o2 = ab * r0 + eg0 + fo[0], ab * r1 + eg1 + fo[1], ab * r2 + eg2 + fo[2]
            z0, z1, z2 = (z0 + half * p0) * damp, (z1 + half * p1) * damp, (z2 + half * p2) * damp
            e0, e1, e2 = (e0 + half * o0) * damp, (e1 + half * o1) * damp, (e2 + half * o2) * damp
            ap0, ap1, ap2 = p0 - a * z0, p1 - a * z1, p2 - a * z2
            ao0, ao1, ao2 = o0 - a * e0, o1 - a * e1, o2 - a * e2
            rows.append((y0, y1, y2, *q, z0, z1, z2, e0, e1, e2))
        out = np.array(rows)
        acc_p, acc_o = np.array([ap0, ap1, ap2]), np.array([ao0, ao1, ao2])
        return out[:, :3], out[:, 3:7], out[:, 7:10], out[:, 10:13], acc_p, acc_o


def _sample(P: np.ndarray, Q: np.ndarray, V: np.ndarray, Om: np.ndarray, sgrid: np.ndarray, T: float,
            times: np.ndarray | None) -> tuple[np.ndarray, ...]:
    """The integrated states at ``times`` (s, clipped to ``[0, T]``; None: the grid ``sgrid * T`` itself),
    linear between grid points (quaternions renormalised): ``(ts, P, Q, V, Om)``."""
    if times is None:
        return sgrid * T, P, Q, V, Om
    n = len(sgrid) - 1
    h = T / n
    ts = np.clip(np.asarray(times, float), 0.0, T)
    u = ts / h
    i = np.minimum(np.floor(u).astype(int), n - 1)
    fr = (u - i)[:, None]
    Ps = P[i] * (1 - fr) + P[i + 1] * fr
    Vs = V[i] * (1 - fr) + V[i + 1] * fr
    Os = Om[i] * (1 - fr) + Om[i + 1] * fr
    Qs = quat_normalize(Q[i] * (1 - fr) + Q[i + 1] * fr)
    return ts, Ps, Qs, Vs, Os


def _corrected(s: np.ndarray, T: float, Ps: np.ndarray, Qs: np.ndarray, Vs: np.ndarray, Os: np.ndarray,
               dp: np.ndarray, dv: np.ndarray, r_T: np.ndarray, dr_dot: np.ndarray) -> tuple[np.ndarray, ...]:
    """The samples at phases ``s`` with the quintic terminal correction that removes the end residuals
    (position ``dp``, velocity ``dv``, rotation ``r_T`` and its rate ``dr_dot``): ``(P, Q, V, Om)``."""
    c, dc = _quintic(s, dp, dv * T)
    Ps = Ps + c
    Vs = Vs + dc / T
    r, dr = _quintic(s, r_T, dr_dot * T)
    dr = dr / T
    Qs = quat_normalize(quat_mul_wxyz(quat_from_rotvec_wxyz(r), Qs))
    R_c = quat_to_matrix_wxyz(quat_from_rotvec_wxyz(r))
    Os = so3_left_jacobian_apply(r, dr) + np.einsum("nij,nj->ni", R_c, Os)
    return Ps, Qs, Vs, Os
