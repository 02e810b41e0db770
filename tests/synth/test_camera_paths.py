"""The hemisphere camera walks (continuous and keyed) are smooth, stay on their sphere and band, look at the target."""

import numpy as np

from synth.config import CameraPathConfig
from synth.motion.camera_paths import hemisphere_key_walk, hemisphere_walk, look_at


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


def test_key_walk_passes_its_keys_on_the_sphere_with_the_paper_camera_speed():
    """The authors' static camera (design.md section 6): camera centre speed median ~0.58 m/s, p90 ~1.56 m/s,
    viewing direction ~2.2 deg per frame. Pooled over 10 scenes the key walk lands within 25 %; it stays on its
    sphere, looks at the target, and is C2 (no jump in the frame-to-frame velocity change at the keys)."""
    cfg = CameraPathConfig(radius=0.5, elevation_deg=(25.0, 75.0), key_interval_s=1 / 3, key_step_deg=32.0)
    rng = np.random.default_rng(0)
    speed, view = [], []
    for _ in range(10):
        T = hemisphere_key_walk(cfg, 351, 30.0, rng)
        p, z = T[:, :3, 3], T[:, :3, 2]
        assert np.allclose(np.linalg.norm(p, axis=1), 0.5)
        assert np.allclose(z, -p / 0.5)
        el = np.degrees(np.arcsin(p[:, 2] / 0.5))
        assert el.min() > 15.0 and el.max() < 85.0  # the band, up to the spline's small overshoot between keys
        speed.append(np.linalg.norm(np.diff(p, axis=0), axis=1) * 30.0)
        view.append(np.degrees(np.arccos(np.clip((z[1:] * z[:-1]).sum(1), -1.0, 1.0))))
    speed, view = np.concatenate(speed), np.concatenate(view)
    assert 0.75 * 0.58 < np.median(speed) < 1.25 * 0.58
    assert 0.75 * 1.56 < np.percentile(speed, 90) < 1.25 * 1.56
    assert 0.75 * 2.2 < np.median(view) < 1.25 * 2.2
    # C2: the second difference of positions is continuous across keys (every 10 frames)
    acc = np.linalg.norm(np.diff(p, 2, axis=0), axis=1)
    jerk = np.linalg.norm(np.diff(p, 3, axis=0), axis=1)
    assert np.percentile(jerk, 99) < 0.5 * acc.max()


def test_key_walk_is_deterministic_for_a_seed():
    cfg = CameraPathConfig(key_interval_s=0.5)
    a = hemisphere_key_walk(cfg, 40, 30.0, np.random.default_rng(5))
    b = hemisphere_key_walk(cfg, 40, 30.0, np.random.default_rng(5))
    assert np.array_equal(a, b)
