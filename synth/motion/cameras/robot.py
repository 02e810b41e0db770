"""``kind: robot``: an eye-in-hand camera on a Franka Panda (``synth.motion.robot``); its measured poses come
from the measured joints and hand-eye calibration, not from ``measured_noise``."""

from __future__ import annotations

import numpy as np

from synth.config import CameraPathConfig
from synth.motion.cameras import CameraMotion, Region
from synth.motion.robot import random_robot_camera


def motion(tc: CameraPathConfig, fps: float, times: np.ndarray, sub_times: np.ndarray, rng: np.random.Generator,
           rng_meas: np.random.Generator) -> CameraMotion:
    robot = random_robot_camera(rng, tc.robot)
    T = robot.true_poses(times)
    measured = robot.measured_poses(times, rng_meas)
    extra = {"robot_joints": robot.joints.at(times), "T_flange_cam": robot.T_fc,
             "T_flange_cam_measured": robot.T_fc_measured}
    sub = robot.true_poses(sub_times) if len(sub_times) else np.zeros((0, 4, 4))
    return CameraMotion(T, sub, measured, extra)


def depth_reach(tc: CameraPathConfig, region: Region) -> tuple[float, str]:
    corners, name = region()
    reach = float(np.linalg.norm(corners - np.asarray(tc.robot.camera_position, float), axis=1).max())
    return reach, f"{reach:.2f} m from the robot camera position to the far corner of {name}"
