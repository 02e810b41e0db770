"""The hemisphere camera walk is smooth, stays on its sphere and band, and looks at the target."""

import numpy as np

from synth.config import CameraPathConfig
from synth.motion.camera_paths import hemisphere_walk, look_at


def test_look_at_points_the_optical_axis_at_the_target_with_image_y_down():
    T = look_at(np.array([0.3, -0.2, 0.4]), np.zeros(3))
    z = T[:3, 2]
    assert np.allclose(z, -T[:3, 3] / np.linalg.norm(T[:3, 3]))
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3)) and np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    assert T[2, 1] < 0  # image y axis has a downward world component
    assert abs(T[2, 0]) < 1e-12  # image x axis is horizontal


def test_walk_is_smooth_with_bounded_acceleration_and_stays_in_its_band():
    cfg = CameraPathConfig(radius=0.5, elevation_deg=(25.0, 75.0))
    fps = 30.0
    T = hemisphere_walk(cfg, 351, fps, np.random.default_rng(0))
    p = T[:, :3, 3]
    assert np.allclose(np.linalg.norm(p, axis=1), 0.5)
    el = np.degrees(np.arcsin(p[:, 2] / 0.5))
    assert el.min() >= 25.0 - 1e-9 and el.max() <= 75.0 + 1e-9
    v = np.diff(p, axis=0) * fps
    a = np.diff(v, axis=0) * fps
    assert np.linalg.norm(v, axis=1).max() < 1.0  # m/s, no jumps
    assert np.linalg.norm(a, axis=1).max() < 3.0  # m/s^2, bounded acceleration
    # orientation: angle between consecutive frames stays small and changes smoothly
    dR = [np.arccos(np.clip((np.trace(T[k, :3, :3].T @ T[k + 1, :3, :3]) - 1) / 2, -1, 1)) for k in range(350)]
    w = np.array(dR) * fps
    assert w.max() < np.radians(90) and np.abs(np.diff(w)).max() * fps < np.radians(300)


def test_walk_is_deterministic_for_a_seed():
    cfg = CameraPathConfig()
    a = hemisphere_walk(cfg, 50, 30.0, np.random.default_rng(5))
    b = hemisphere_walk(cfg, 50, 30.0, np.random.default_rng(5))
    c = hemisphere_walk(cfg, 50, 30.0, np.random.default_rng(6))
    assert np.array_equal(a, b) and not np.allclose(a, c)
