"""Cartesian impedance control of the Panda's flange (Khatib's operational-space form, as Franka's
``cartesian_impedance_example_controller``), one call per 1 kHz tick.

``tau = J^T (K e - D J qdot) + (I - J^T Jbar^T) (k_ns (q_0 - q) - d_ns qdot) + h(q, qdot)`` with ``J`` the flange
Jacobian in the world-aligned frame (rows ``[v; omega]``, pinocchio's order), ``e = [p_des - p;
log(R_des R^T)]`` (pinocchio's ``log3``: C++, this runs at 1 kHz) saturated in norm,
``D = 2 zeta sqrt(K diag(Lambda))``, ``Lambda = (J M^-1 J^T)^-1``, ``Jbar = M^-1 J^T Lambda``, plus a joint-limit
avoidance torque (``limit_torque``), and ``h`` gravity plus Coriolis (the Panda's firmware compensates gravity; we do
it here). Poses are ``T_wf`` (flange in the world, m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pandaloop.config import ControllerConfig
from pandaloop.model import PandaArm

INERTIA_EVERY = 10  # ticks between refreshes of the task inertia and the null-space projector
LIMIT_ZONE = 0.2  # rad
LIMIT_GAIN = 1.0  # fraction of the effort limit pushed back at the joint limit


def saturate(v: np.ndarray, limit: float) -> np.ndarray:
    """``v`` scaled down to norm ``limit`` when longer."""
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


@dataclass
class ControlOutput:
    """One tick: torque (7,) before clipping, flange pose ``T_wf`` and twist ``[v; omega]`` (world), error (6,)."""

    tau: np.ndarray
    T_wf: np.ndarray
    twist: np.ndarray
    error: np.ndarray


class ImpedanceController:
    """Holds pinocchio's work data; ``step(q, qdot, T_wf_des)`` gives the torque command."""

    def __init__(self, arm: PandaArm, cfg: ControllerConfig, T_wb: np.ndarray, q_rest: np.ndarray,
                 armature: float = 0.0):
        import pinocchio as pin

        self.pin, self.arm, self.cfg = pin, arm, cfg
        self.data = arm.model.createData()
        self.T_wb = np.asarray(T_wb, float)
        self.R_wb = self.T_wb[:3, :3]
        self.q_rest = np.asarray(q_rest, float).copy()
        self.armature = float(armature)  # the motors' reflected inertia, part of the joint-space inertia
        self._R6 = np.kron(np.eye(2), self.R_wb)  # base-aligned -> world-aligned Jacobian rows
        self._I6, self._I7 = np.eye(6), np.eye(arm.model.nv)
        self._tick = 0
        self._D = np.zeros(6)
        self._N = self._I7.copy()
        self._zero7 = np.zeros(arm.model.nv)
        self.K = np.array([cfg.stiffness_t] * 3 + [cfg.stiffness_r] * 3)
        self.k_ns = cfg.nullspace_stiffness
        self.d_ns = 2.0 * np.sqrt(cfg.nullspace_stiffness * 0.1)  # ~critical for ~0.1 kg m^2 per joint

    def flange_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_wf`` for joint angles ``q`` (7,)."""
        pin = self.pin
        pin.framesForwardKinematics(self.arm.model, self.data, q)
        return self.T_wb @ self.data.oMf[self.arm.flange_id].homogeneous

    def step(self, q: np.ndarray, qd: np.ndarray, T_wf_des: np.ndarray) -> ControlOutput:
        pin, m, d = self.pin, self.arm.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.framesForwardKinematics(m, d, q)
        T_wf = self.T_wb @ d.oMf[self.arm.flange_id].homogeneous
        J = self._R6 @ pin.getFrameJacobian(m, d, self.arm.flange_id, pin.LOCAL_WORLD_ALIGNED)  # world-aligned
        h = pin.nonLinearEffects(m, d, q, qd)
        if self._tick % INERTIA_EVERY == 0:
            # task inertia, damping and null-space projector: they change slowly with q, and numpy's small
            # inverses cost ~0.1 ms, so they are refreshed every INERTIA_EVERY ticks (100 Hz at 1 kHz)
            pin.crba(m, d, q)
            M = np.triu(d.M) + np.triu(d.M, 1).T + self.armature * self._I7
            Minv = np.linalg.inv(M)
            Lam = np.linalg.inv(J @ Minv @ J.T + 1e-6 * self._I6)
            self._D = 2.0 * self.cfg.damping_ratio * np.sqrt(self.K * np.clip(np.diag(Lam), 1e-6, None))
            self._N = self._I7 - J.T @ (Minv @ J.T @ Lam).T
        self._tick += 1
        twist = J @ qd
        e = np.concatenate([saturate(T_wf_des[:3, 3] - T_wf[:3, 3], self.cfg.max_error_t),
                            saturate(pin.log3(T_wf_des[:3, :3] @ T_wf[:3, :3].T), self.cfg.max_error_r)])
        F = self.K * e - self._D * twist
        tau0 = self.k_ns * (self.q_rest - q) - self.d_ns * qd
        tau = J.T @ F + self._N @ tau0 + h + self.limit_torque(q, qd)
        return ControlOutput(tau, T_wf, twist, e)

    def limit_torque(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joint-limit avoidance (as Franka's own controllers have): inside ``LIMIT_ZONE`` rad of a limit, a
        push away growing linearly to ``LIMIT_GAIN`` of the joint's effort limit at the limit, plus damping."""
        a = self.arm
        if np.all((q > a.lower + LIMIT_ZONE) & (q < a.upper - LIMIT_ZONE)):
            return self._zero7
        lo = np.clip((a.lower + LIMIT_ZONE - q) / LIMIT_ZONE, 0.0, 1.0)
        hi = np.clip((q - (a.upper - LIMIT_ZONE)) / LIMIT_ZONE, 0.0, 1.0)
        inside = (lo > 0) | (hi > 0)
        return LIMIT_GAIN * a.effort * (lo - hi) - inside * 0.2 * a.effort * qd
