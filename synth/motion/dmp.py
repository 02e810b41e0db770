"""Cartesian dynamic movement primitives (position + unit quaternion), after Ude et al. 2014, with start and goal
velocities that are honoured.

Equations (design.md section 6), canonical time ``tau`` = the segment duration ``T`` (s):

- canonical system ``tau x' = -alpha_x x``, ``x(0) = 1``; ``alpha_x = ln(100)`` so that ``x(T) = 0.01``;
- forcing ``f(x) = (sum_i w_i psi_i(x) / sum_i psi_i(x)) x``, Gaussian bases ``psi_i = exp(-h_i (x - c_i)^2)`` with
  centres ``c_i = exp(-alpha_x linspace(0, 1, n))`` (evenly spaced in time) and ``h_i = 1 / (c_{i+1} - c_i)^2``;
- position ``tau z' = alpha_z (beta_z (g_m - y) + tau v_g - z) + f_p(x)``, ``tau y' = z``;
- orientation ``tau eta' = alpha_z (beta_z 2 log(g_m^q * conj(q)) + tau omega_g - eta) + f_o(x)``,
  ``tau q' = 0.5 eta * q`` (Hamilton product, w-first; ``eta / tau`` is the *world-frame* angular velocity).

**Velocities.** The start velocity is an initial condition: ``z(0) = tau v0``, ``eta(0) = tau omega0``, so the
rollout starts with exactly ``v0``, ``omega0``. For the goal velocity we use the *moving-target* DMP (Kober et al.
2010; Muelling et al. 2013): the attractor ``g_m(t) = g + v_g (t - T)`` (orientation:
``g_m^q(t) = Exp(omega_g (t - T)) * g``) moves with the goal velocity and passes the goal at ``t = T``; the
``tau v_g`` / ``tau omega_g`` feed-forward terms make the error ``y - g_m`` obey the classical DMP, so the system
converges onto the moving target. With ``v_g = omega_g = 0`` this is the classical Ude et al. DMP.

A DMP only converges asymptotically, and ``f(x(T)) = 0.01 * w`` is not zero, so the raw rollout misses the goal
state at ``T`` by a small residual (``DmpRollout.residual``; typically < 1e-2 of the forcing scale / (alpha beta)).
With ``terminal_correction=True`` (default) a quintic correction ``c(s)``, ``s = t / T``, with
``c = c' = c'' = 0`` at ``s = 0`` and ``c(1) = residual``, ``c'(1) = velocity residual``, ``c''(1) = 0``, is added
(position: ``y + c``; orientation: ``Exp(c_r) * q``). Guarantees of the corrected rollout:

- start pose, linear and angular velocity: exactly ``p0, q0, v0, omega0`` (the correction and its derivative vanish
  at ``t = 0``);
- end pose and velocity: exactly ``g``, ``q_goal`` (up to the quaternion's sign, which stays continuous along the
  trajectory), ``v_goal``, ``omega_goal``, to floating-point precision;
- reported velocities are the analytic ones of the corrected curve; finite differences of the sampled poses agree
  with them to O(dt) of the internal step (1 ms) plus the sampling step's own FD error.

Integration: semi-implicit Euler with step ``<= dt`` (default 1 ms, the segment split evenly) and the quaternion
exponential update ``q <- Exp(h eta / tau) * q`` (unit and continuous: no sign flips). Samples at arbitrary times in
``[0, T]`` interpolate the dense states (linear / normalised linear for quaternions), then apply the correction.
The goal quaternion's sign is chosen in the hemisphere of ``q0`` so that ``log`` takes the short way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.motion.se3 import (
    make_continuous,
    pose_from_pq,
    quat_conj,
    quat_exp,
    quat_from_rotvec,
    quat_log,
    quat_mul,
    quat_normalize,
    quat_shortest,
    quat_to_matrix,
    quat_to_rotvec,
    so3_exp,
    so3_left_jacobian,
)

ALPHA_X_DEFAULT = math.log(100.0)  # x(T) = 0.01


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
    goal state at ``T`` before the terminal correction (zeros are not implied when the correction is off)."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    residual: np.ndarray

    def poses(self) -> np.ndarray:
        """``T_wo`` (n, 4, 4)."""
        return pose_from_pq(self.p, self.q)

    def body_twists(self) -> np.ndarray:
        """Body-frame twists (n, 6) ``[omega_b; v_b]`` with ``omega_b = R^T omega``, ``v_b = R^T v``, so that
        ``T(t + dt) ~= T(t) @ se3_exp(twist * dt)``."""
        R = quat_to_matrix(self.q)
        return np.concatenate([np.einsum("nji,nj->ni", R, self.omega), np.einsum("nji,nj->ni", R, self.v)], axis=1)


def _quintic(s: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c(s)`` and ``dc/ds`` of the quintic with c = c' = c'' = 0 at 0, c(1) = a, c'(1) = b, c''(1) = 0.
    ``s`` (n,), ``a``, ``b`` (3,) -> (n, 3) each."""
    c3, c4, c5 = 10 * a - 4 * b, -15 * a + 7 * b, 6 * a - 3 * b
    s = s[:, None]
    return c3 * s**3 + c4 * s**4 + c5 * s**5, 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4


def _left_jacobian_apply(r: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Rows ``J_l(r_k) d_k`` (n, 3) of the SO(3) left Jacobian, vectorised."""
    th = np.linalg.norm(r, axis=1, keepdims=True)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    rxd = np.cross(r, d)
    return d + a * rxd + b * np.cross(r, rxd)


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
        d = np.diff(self.centres)
        self.widths = np.concatenate([1.0 / d**2, [1.0 / d[-1] ** 2]])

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
        q = make_continuous(quat_normalize(q))
        s = t - t[0]
        tau = s[-1]
        v = np.gradient(p, s, axis=0, edge_order=2)
        acc = np.gradient(v, s, axis=0, edge_order=2)
        dq = np.gradient(q, s, axis=0, edge_order=2)
        omega = 2.0 * quat_mul(dq, quat_conj(q))[:, 1:]
        domega = np.gradient(omega, s, axis=0, edge_order=2)
        a, b = self.alpha_z, self.beta_z
        g, vg = p[-1], v[-1]
        gm = g + np.outer(s - tau, vg)
        f_p = tau**2 * acc - a * (b * (gm - p) + tau * vg - tau * v)
        gq, wg = q[-1], omega[-1]
        gqm = quat_mul(quat_exp(0.5 * np.outer(s - tau, wg)), gq)
        err = 2.0 * quat_log(quat_mul(gqm, quat_conj(q)))
        f_o = tau**2 * domega - a * (b * err + tau * wg - tau * omega)
        Phi = self.basis_matrix(self.phase(s / tau))
        A = Phi.T @ Phi + ridge * np.trace(Phi.T @ Phi) * np.eye(self.n_basis)
        W = np.linalg.solve(A, Phi.T @ np.concatenate([f_p, f_o], axis=1))
        return DmpWeights(W[:, :3].T.copy(), W[:, 3:].T.copy())

    # -- rollout -----------------------------------------------------------------------------------------------
    def rollout(self, p0: np.ndarray, q0: np.ndarray, p_goal: np.ndarray, q_goal: np.ndarray, duration: float,
                weights: DmpWeights | None = None, v0: np.ndarray | None = None, omega0: np.ndarray | None = None,
                v_goal: np.ndarray | None = None, omega_goal: np.ndarray | None = None,
                times: np.ndarray | None = None, terminal_correction: bool = True) -> DmpRollout:
        """Integrate from ``(p0, q0, v0, omega0)`` to ``(p_goal, q_goal, v_goal, omega_goal)`` over ``duration`` s.

        Positions m, quaternions w-first (``q_goal``'s sign is replaced by the one nearest ``q0``), velocities in the
        world frame (m/s, rad/s; default zero). ``times`` (s from the start, within ``[0, duration]``; default the
        dense internal grid) are the sample times of the returned :class:`DmpRollout`."""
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
        n = max(1, math.ceil(T / self.dt - 1e-9))
        h = T / n
        sgrid = np.arange(n + 1) / n
        Phi = self.basis_matrix(self.phase(sgrid))
        f_p = Phi @ np.asarray(W.position, float).T
        f_o = Phi @ np.asarray(W.orientation, float).T
        tg = sgrid * T - T
        gm = g + np.outer(tg, vg)
        gqm = quat_mul(quat_exp(0.5 * np.outer(tg, wg)), gq)
        P, Q, V, Om = self._integrate(p0, q0, T * v0, T * w0, gm, gqm, T * vg, T * wg, f_p, f_o, h / T)
        V /= T
        Om /= T

        # terminal residuals of the raw rollout
        dp = g - P[-1]
        dv = vg - V[-1]
        r_T = quat_to_rotvec(quat_shortest(quat_mul(gq, quat_conj(Q[-1])), np.array([1.0, 0, 0, 0])))
        R_T = so3_exp(r_T)
        dr_dot = np.linalg.solve(so3_left_jacobian(r_T), wg - R_T @ Om[-1])
        residual = np.stack([dp, dv, r_T, wg - Om[-1]])

        # sample
        if times is None:
            ts = sgrid * T
            Ps, Qs, Vs, Os = P, Q, V, Om
        else:
            ts = np.clip(np.asarray(times, float), 0.0, T)
            u = ts / h
            i = np.minimum(np.floor(u).astype(int), n - 1)
            fr = (u - i)[:, None]
            Ps = P[i] * (1 - fr) + P[i + 1] * fr
            Vs = V[i] * (1 - fr) + V[i + 1] * fr
            Os = Om[i] * (1 - fr) + Om[i + 1] * fr
            Qs = quat_normalize(Q[i] * (1 - fr) + Q[i + 1] * fr)
        if terminal_correction:
            s = ts / T
            c, dc = _quintic(s, dp, dv * T)
            Ps = Ps + c
            Vs = Vs + dc / T
            r, dr = _quintic(s, r_T, dr_dot * T)
            dr = dr / T
            Qs = quat_normalize(quat_mul(quat_from_rotvec(r), Qs))
            Os = _left_jacobian_apply(r, dr) + np.einsum("nij,nj->ni", quat_to_matrix(quat_from_rotvec(r)), Os)
        return DmpRollout(ts, Ps, Qs, Vs, Os, residual)

    def _integrate(self, y, q, z, eta, gm, gqm, zg, etag, f_p, f_o, hs):
        """Semi-implicit Euler on the dense grid; ``hs = h / tau``. Returns p, q, z, eta (n+1 rows each)."""
        a, b = self.alpha_z, self.beta_z
        n = len(f_p) - 1
        P = np.empty((n + 1, 3))
        Q = np.empty((n + 1, 4))
        Z = np.empty((n + 1, 3))
        E = np.empty((n + 1, 3))
        y = [float(c) for c in y]
        z = [float(c) for c in z]
        e = [float(c) for c in eta]
        qw, qx, qy, qz = (float(c) for c in q)
        gm, gqm, f_p, f_o = gm.tolist(), gqm.tolist(), f_p.tolist(), f_o.tolist()
        zg = [float(c) for c in zg]
        eg = [float(c) for c in etag]
        sqrt, atan2, cos, sin = math.sqrt, math.atan2, math.cos, math.sin
        for k in range(n + 1):
            P[k] = y
            Q[k] = (qw, qx, qy, qz)
            Z[k] = z
            E[k] = e
            if k == n:
                break
            g, fp, fo = gm[k], f_p[k], f_o[k]
            for j in range(3):
                z[j] += hs * (a * (b * (g[j] - y[j]) + zg[j] - z[j]) + fp[j])
                y[j] += hs * z[j]
            # err = 2 log(gqm * conj(q))
            gw, gx, gy, gz = gqm[k]
            ew = gw * qw + gx * qx + gy * qy + gz * qz
            ex = -gw * qx + gx * qw - gy * qz + gz * qy
            ey = -gw * qy + gx * qz + gy * qw - gz * qx
            ez = -gw * qz - gx * qy + gy * qx + gz * qw
            nu = sqrt(ex * ex + ey * ey + ez * ez)
            sc = 2.0 * atan2(nu, ew) / nu if nu > 1e-12 else 2.0
            err = (sc * ex, sc * ey, sc * ez)
            for j in range(3):
                e[j] += hs * (a * (b * err[j] + eg[j] - e[j]) + fo[j])
            # q <- Exp(0.5 * hs * eta) * q
            vx, vy, vz = 0.5 * hs * e[0], 0.5 * hs * e[1], 0.5 * hs * e[2]
            th = sqrt(vx * vx + vy * vy + vz * vz)
            c = cos(th)
            s = sin(th) / th if th > 1e-12 else 1.0
            dw, dx, dy, dz = c, s * vx, s * vy, s * vz
            qw, qx, qy, qz = (dw * qw - dx * qx - dy * qy - dz * qz, dw * qx + dx * qw + dy * qz - dz * qy,
                              dw * qy - dx * qz + dy * qw + dz * qx, dw * qz + dx * qy - dy * qx + dz * qw)
            nq = sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
        return P, Q, Z, E
