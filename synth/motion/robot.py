"""Eye-in-hand camera on a Franka Panda: smooth random joint motion, forward kinematics (pinocchio) and measured
camera poses with joint-reading and hand-eye calibration errors; plus :func:`noisy_pose` for a free camera.

World placement (defaults of :class:`RobotConfig`): the table top is the plane ``z = 0`` with the scene centred
at the world origin; the robot base frame ``panda_link0`` stands on the table plane at ``base_xyz = (-0.6, 0, 0)``
(yaw ``base_yaw_deg = 0``: its x axis points at the table centre). The nominal configuration is solved by inverse
kinematics so that the camera sits at ``camera_position`` and looks at ``look_at`` (image x horizontal), and the
joints then move around it by sums of low-frequency sinusoids, so the camera keeps looking roughly at the target.

Frames: the flange frame is pinocchio's ``panda_hand`` (origin at the flange, z = approach axis, y = finger
opening direction). The camera is OpenCV (x right, y down, z forward) and looks along the hand's z axis:
``T_fc = [[0, -1, 0, tx], [1, 0, 0, ty], [0, 0, 1, tz]]`` (a +90 deg turn about z) with the offset
``hand_eye_xyz`` in the flange frame. True camera pose: ``T_wc = T_wb FK_bf(q) T_fc``. Measured:
``T_wb FK_bf(q + n_q) T_fc'`` with ``n_q ~ N(0, joint_noise^2)`` per arm joint and frame and
``T_fc' = T_fc Exp([d_r; d_t])`` fixed per scene, ``d_r ~ N(0, hand_eye_sigma_r^2 I)``,
``d_t ~ N(0, hand_eye_sigma_t^2 I)`` (right perturbation, ``[omega; v]``).

pinocchio is imported lazily (first call that needs the model).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from posecore.geometry import se3_exp
from synth.config import RobotConfig

N_ARM = 7
FLANGE_FRAME = "panda_hand"
R_FLANGE_CAM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
DEFAULT_ROBOT = RobotConfig()  # a frozen config: safe as a shared default argument


@functools.lru_cache(maxsize=1)
def load_panda():
    """``(model, flange_frame_id)`` of the Panda from ``example_robot_data`` (offline). nq = 9: 7 arm joints and 2
    finger joints (kept at 0)."""
    import example_robot_data

    robot = example_robot_data.load("panda")
    return robot.model, robot.model.getFrameId(FLANGE_FRAME)


def base_pose(cfg: RobotConfig) -> np.ndarray:
    """``T_wb``: the robot base ``panda_link0`` in the world."""
    c, s = math.cos(math.radians(cfg.base_yaw_deg)), math.sin(math.radians(cfg.base_yaw_deg))
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = cfg.base_xyz
    return T


def hand_eye_transform(xyz: tuple[float, float, float] = RobotConfig.hand_eye_xyz) -> np.ndarray:
    """``T_fc``: OpenCV camera in the flange (``panda_hand``) frame, looking along the hand's z (approach) axis."""
    T = np.eye(4)
    T[:3, :3] = R_FLANGE_CAM
    T[:3, 3] = xyz
    return T


def flange_poses(q: np.ndarray) -> np.ndarray:
    """``T_bf`` (n, 4, 4): forward kinematics of the flange in the base frame for joint vectors ``q`` (n, 7 or 9)."""
    import pinocchio as pin

    model, fid = load_panda()
    data = model.createData()
    q = np.atleast_2d(np.asarray(q, float))
    out = np.empty((len(q), 4, 4))
    full = np.zeros(model.nq)
    for k, qk in enumerate(q):
        full[:N_ARM] = qk[:N_ARM]
        pin.framesForwardKinematics(model, data, full)
        out[k] = data.oMf[fid].homogeneous
    return out


def camera_poses(q: np.ndarray, T_wb: np.ndarray, T_fc: np.ndarray) -> np.ndarray:
    """``T_wc = T_wb FK_bf(q) T_fc`` (n, 4, 4)."""
    return T_wb @ flange_poses(q) @ T_fc


def nominal_configuration(cfg: RobotConfig = DEFAULT_ROBOT, T_fc: np.ndarray | None = None,
                          tol: float = 1e-6, iters: int = 500) -> np.ndarray:
    """Arm joints (7,) placing the camera at ``cfg.camera_position`` looking at ``cfg.look_at`` (image x horizontal):
    damped least-squares IK from the model's default configuration, kept inside the joint limits (5 deg margin).
    Raises ``ValueError`` if the pose is out of reach."""
    import pinocchio as pin

    from synth.motion.camera_paths import look_at

    model, fid = load_panda()
    data = model.createData()
    T_fc = hand_eye_transform(cfg.hand_eye_xyz) if T_fc is None else T_fc
    T_wc = look_at(np.asarray(cfg.camera_position, float), np.asarray(cfg.look_at, float))
    target = pin.SE3(np.linalg.inv(base_pose(cfg)) @ T_wc @ np.linalg.inv(T_fc))
    lo = model.lowerPositionLimit[:N_ARM] + math.radians(5)
    hi = model.upperPositionLimit[:N_ARM] - math.radians(5)
    q = pin.neutral(model)
    q[:N_ARM] = [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
    err = np.inf
    for _ in range(iters):
        pin.framesForwardKinematics(model, data, q)
        dM = data.oMf[fid].actInv(target)
        e = pin.log6(dM).vector
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = pin.Jlog6(dM.inverse()) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, :N_ARM]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), e)
        q[:N_ARM] = np.clip(q[:N_ARM] + 0.5 * dq, lo, hi)
    if err > 1e-4:
        raise ValueError(f"camera pose at {cfg.camera_position} looking at {cfg.look_at} is out of the Panda's "
                         f"reach from base {cfg.base_xyz} (IK residual {err:.3g})")
    return q[:N_ARM].copy()


@dataclass(frozen=True)
class JointPath:
    """``q(t) = q_nom + sum_j A_j sin(2 pi f_j t + phi_j)`` per arm joint (rad; ``A``, ``f``, ``phi`` (n_sines, 7)).
    Smooth; ``|q - q_nom| <= sum_j A_j``, ``|q'| <= sum 2 pi f A``, ``|q''| <= sum (2 pi f)^2 A``."""

    q_nom: np.ndarray
    amp: np.ndarray
    freq: np.ndarray
    phase: np.ndarray

    def at(self, times: np.ndarray) -> np.ndarray:
        """Joint angles (n, 7) at ``times`` (s)."""
        t = np.atleast_1d(np.asarray(times, float))[:, None, None]
        return self.q_nom + np.sum(self.amp * np.sin(2 * np.pi * self.freq * t + self.phase), axis=1)

    def velocity(self, times: np.ndarray) -> np.ndarray:
        """Joint velocities (n, 7) rad/s at ``times`` (s)."""
        t = np.atleast_1d(np.asarray(times, float))[:, None, None]
        w = 2 * np.pi * self.freq
        return np.sum(self.amp * w * np.cos(w * t + self.phase), axis=1)


@dataclass(frozen=True)
class RobotCamera:
    """A scene's robot camera: base ``T_wb``, true hand-eye ``T_fc``, the slightly wrong calibrated one
    ``T_fc_measured`` and the joint path."""

    cfg: RobotConfig
    T_wb: np.ndarray
    T_fc: np.ndarray
    T_fc_measured: np.ndarray
    joints: JointPath

    def true_poses(self, times: np.ndarray) -> np.ndarray:
        """True ``T_wc`` (n, 4, 4) at ``times`` (s)."""
        return camera_poses(self.joints.at(times), self.T_wb, self.T_fc)

    def measured_poses(self, times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Measured ``T_wc`` (n, 4, 4): FK of joint readings with N(0, ``joint_noise``^2) noise (fresh per call and
        frame, from ``rng``) composed with ``T_fc_measured``."""
        q = self.joints.at(times)
        if self.cfg.joint_noise > 0:
            q = q + rng.normal(0.0, self.cfg.joint_noise, q.shape)
        return camera_poses(q, self.T_wb, self.T_fc_measured)


def random_robot_camera(rng: np.random.Generator, cfg: RobotConfig = DEFAULT_ROBOT) -> RobotCamera:
    """Draw a joint path (amplitudes split randomly among the sines and capped by the distance of the nominal
    configuration to the joint limits, frequencies, phases) and a hand-eye calibration error, from ``rng``."""
    model, _ = load_panda()
    T_fc = hand_eye_transform(cfg.hand_eye_xyz)
    q_nom = nominal_configuration(cfg, T_fc)
    room = np.minimum(q_nom - model.lowerPositionLimit[:N_ARM], model.upperPositionLimit[:N_ARM] - q_nom)
    amp_total = np.minimum(cfg.amplitude, np.maximum(room - math.radians(2), 0.0))
    split = rng.dirichlet(np.ones(cfg.n_sines), size=N_ARM).T  # (n_sines, 7), columns sum to 1
    amp = split * amp_total
    freq = rng.uniform(cfg.min_frequency_hz, cfg.max_frequency_hz, (cfg.n_sines, N_ARM))
    phase = rng.uniform(0.0, 2 * np.pi, (cfg.n_sines, N_ARM))
    d = np.concatenate([rng.normal(0.0, math.radians(cfg.hand_eye_sigma_r_deg), 3),
                        rng.normal(0.0, cfg.hand_eye_sigma_t, 3)])
    return RobotCamera(cfg, base_pose(cfg), T_fc, T_fc @ se3_exp(d), JointPath(q_nom, amp, freq, phase))


def robot_camera_trajectory(rng: np.random.Generator, n_frames: int, fps: float,
                            cfg: RobotConfig = DEFAULT_ROBOT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(T_wc_true, T_wc_measured, q)`` at frame times ``k / fps``: (n, 4, 4), (n, 4, 4) and joints (n, 7)."""
    cam = random_robot_camera(rng, cfg)
    t = np.arange(n_frames) / float(fps)
    return cam.true_poses(t), cam.measured_poses(t, rng), cam.joints.at(t)


def noisy_pose(T: np.ndarray, rng: np.random.Generator, sigma_t: float, sigma_r: float) -> np.ndarray:
    """Measured pose(s) ``T Exp([d_r; d_t])`` (right perturbation, i.e. noise in the body / camera frame):
    ``d_r ~ N(0, sigma_r^2 I)`` rad, ``d_t ~ N(0, sigma_t^2 I)`` m, independent per pose. ``T`` (4, 4) or
    (n, 4, 4)."""
    T = np.asarray(T, float)
    flat = T.reshape(-1, 4, 4)
    out = np.empty_like(flat)
    for k, Tk in enumerate(flat):
        d = np.concatenate([rng.normal(0.0, sigma_r, 3), rng.normal(0.0, sigma_t, 3)])
        out[k] = Tk @ se3_exp(d)
    return out.reshape(T.shape)
