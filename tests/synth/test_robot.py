"""Eye-in-hand Panda camera: FK consistency, smooth motion within limits, measured-pose noise levels."""

import numpy as np
import pytest

from posecore.geometry import rotation_angle

pin = pytest.importorskip("pinocchio")
robot = pytest.importorskip("synth.motion.robot")


def _errors(Ta, Tb):
    dt = np.linalg.norm(Ta[:, :3, 3] - Tb[:, :3, 3], axis=1)
    dr = rotation_angle(np.swapaxes(Ta[:, :3, :3], 1, 2) @ Tb[:, :3, :3])
    return dt, dr


@pytest.fixture(scope="module")
def cam():
    return robot.random_robot_camera(np.random.default_rng(0))


def test_true_pose_is_fk_composed_with_hand_eye(cam):
    model, fid = robot.load_panda()
    data = model.createData()
    t = np.array([0.0, 1.3, 7.9])
    q = cam.joints.at(t)
    T_wc = cam.true_poses(t)
    for k in range(len(t)):
        full = pin.neutral(model)
        full[:7] = q[k]
        pin.framesForwardKinematics(model, data, full)
        expect = cam.T_wb @ data.oMf[model.getFrameId("panda_hand")].homogeneous @ cam.T_fc
        assert np.allclose(T_wc[k], expect, atol=1e-12)
    # camera looks along the hand's approach (z) axis
    assert np.allclose(cam.T_fc[:3, 2], [0, 0, 1])


def test_smooth_within_limits_and_looking_at_target(cam):
    model, _ = robot.load_panda()
    t = np.arange(351) / 30.0
    q = cam.joints.at(t)
    assert np.all(q >= model.lowerPositionLimit[:7]) and np.all(q <= model.upperPositionLimit[:7])
    qd = cam.joints.velocity(t)
    assert np.abs(qd).max() < 0.5 and np.all(np.abs(qd) <= model.velocityLimit[:7])
    assert np.allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=1e-3)
    T = cam.true_poses(t)
    step = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    assert step.max() < 0.01  # < 0.3 m/s
    assert np.abs(np.diff(step)).max() < 1e-3  # no velocity jumps
    d = np.asarray(cam.cfg.look_at) - T[:, :3, 3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.sum(d * T[:, :3, 2], axis=1))).max() < 20.0


def test_nominal_configuration_reaches_requested_view():
    cfg = robot.RobotConfig()
    q = robot.nominal_configuration(cfg)
    T = robot.camera_poses(q[None], robot.base_pose(cfg), robot.hand_eye_transform(cfg.hand_eye_xyz))[0]
    assert np.allclose(T[:3, 3], cfg.camera_position, atol=1e-5)
    f = np.asarray(cfg.look_at) - T[:3, 3]
    assert np.allclose(T[:3, 2], f / np.linalg.norm(f), atol=1e-5)
    with pytest.raises(ValueError, match="reach"):
        robot.nominal_configuration(robot.RobotConfig(camera_position=(1.5, 0.0, 0.5)))


def test_measured_pose_noise_levels(cam):
    t = np.arange(200) / 30.0
    true = cam.true_poses(t)
    meas = cam.measured_poses(t, np.random.default_rng(1))
    dt, dr = _errors(true, meas)
    assert 3e-4 < dt.mean() < 2e-2 and np.radians(0.02) < dr.mean() < np.radians(1.5)
    # zero noise: measured == true
    quiet = robot.random_robot_camera(np.random.default_rng(0), robot.RobotConfig(
        joint_noise=0.0, hand_eye_sigma_t=0.0, hand_eye_sigma_r_deg=0.0))
    assert np.allclose(quiet.measured_poses(t, np.random.default_rng(1)), quiet.true_poses(t), atol=1e-12)
    Tt, Tm, q = robot.robot_camera_trajectory(np.random.default_rng(0), 10, 30.0)
    assert Tt.shape == Tm.shape == (10, 4, 4) and q.shape == (10, 7)


def test_noisy_pose():
    rng = np.random.default_rng(3)
    T = np.tile(np.eye(4), (2000, 1, 1))
    T[:, :3, 3] = [0.1, 0.2, 0.3]
    N = robot.noisy_pose(T, rng, 0.002, np.radians(0.5))
    dt, dr = _errors(T, N)
    assert abs(np.sqrt(np.mean(dt**2)) - 0.002 * np.sqrt(3)) < 3e-4
    assert abs(np.sqrt(np.mean(dr**2)) - np.radians(0.5) * np.sqrt(3)) < np.radians(0.1)
    assert np.allclose(robot.noisy_pose(T[0], rng, 0.0, 0.0), T[0])
