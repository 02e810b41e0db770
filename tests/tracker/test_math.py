"""Pure functions: covariance model, SE(3) exponential, extrapolation, association, output filter."""

import math

import gtsam
import numpy as np
import pytest

from posecore.geometry import se3_exp
from tracker.association import assign, gated_costs
from tracker.config import ConfigError, CovarianceConfig, MotionConfig
from tracker.covariance import (
    camera_cov,
    ellipsoid_volumes,
    load_covariance_yaml,
    measurement_cov,
    ray_direction,
    save_covariance_yaml,
    sigma_of_pixels,
    world_measurement_cov,
)
from tracker.motion_models import MOTION_MODELS
from tracker.motion_models.const_velocity import integration_noise
from tracker.output import confidence_score, suppress


def test_sigma_follows_exponential_and_treats_bad_counts_as_zero():
    assert sigma_of_pixels(2.0, 1e-3, 1000.0) == pytest.approx(2.0 * math.exp(-1.0))
    assert sigma_of_pixels(2.0, 1e-3, -5.0) == 2.0
    assert sigma_of_pixels(2.0, 1e-3, float("nan")) == 2.0


def test_translation_covariance_is_largest_along_the_ray_in_the_object_frame():
    cfg = CovarianceConfig()
    T_co = np.eye(4)
    T_co[:3, :3] = se3_exp(np.array([0.3, -0.2, 1.0, 0, 0, 0]))[:3, :3]
    T_co[:3, 3] = [0.2, -0.1, 0.7]
    cov = measurement_cov(T_co, 10000.0, cfg)
    z_c = ray_direction(T_co[:3, 3])
    z_o = T_co[:3, :3].T @ z_c  # the ray in the object frame
    s_z = cfg.z_a * math.exp(-cfg.z_b * 1e4)
    s_xy = cfg.xy_a * math.exp(-cfg.xy_b * 1e4)
    assert z_o @ cov[3:, 3:] @ z_o == pytest.approx(s_z**2)
    assert np.linalg.eigvalsh(cov[3:, 3:]) == pytest.approx(sorted([s_xy**2, s_xy**2, s_z**2]))
    s_r = cfg.rot_a * math.exp(-cfg.rot_b * 1e4)
    assert np.allclose(cov[:3, :3], s_r**2 * np.eye(3))
    assert np.allclose(cov[:3, 3:], 0)


def test_object_on_optical_axis_and_at_camera_origin_are_defined():
    for t in ([0, 0, 0.5], [0, 0, 0.0]):
        T = np.eye(4)
        T[:3, 3] = t
        cov = measurement_cov(T, 5000.0, CovarianceConfig())
        assert np.all(np.isfinite(cov))
        assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_camera_uncertainty_adds_lever_arm_to_world_measurement():
    T_co = np.eye(4)
    T_co[:3, 3] = [0, 0, 1.0]
    cov_o = np.zeros((6, 6))
    cov = world_measurement_cov(T_co, cov_o, camera_cov(0.0, 1e-3))
    # camera rotation about x moves an object 1 m ahead by 1 mm sideways (y in the object frame)
    assert cov[4, 4] == pytest.approx(1e-6)
    assert cov[0, 0] == pytest.approx(1e-6)


def test_exp_se3_matches_gtsam():
    rng = np.random.default_rng(1)
    for _ in range(20):
        xi = rng.normal(size=6)
        assert np.allclose(se3_exp(xi), gtsam.Pose3.Expmap(xi).matrix(), atol=1e-12)
    assert np.allclose(se3_exp(np.r_[1e-10, 0, 0, 1, 2, 3]), gtsam.Pose3.Expmap(np.r_[1e-10, 0, 0, 1, 2, 3]).matrix())


def test_covariance_grows_with_time_in_every_model():
    m = MotionConfig()
    c0 = np.eye(6) * 1e-6
    state = {"twist": np.zeros(6), "cov_twist": np.eye(6) * 1e-4, "twist_rate": np.zeros(6),
             "cov_twist_rate": np.eye(6) * 1e-3}
    for cls in MOTION_MODELS.values():
        model = cls(m)
        vol = [ellipsoid_volumes(model.extrapolate_cov(c0, state, dt))[0] for dt in (0, 0.1, 1.0)]
        assert vol[0] < vol[1] < vol[2], cls.name
    assert np.all(np.diag(integration_noise(m, 0.0)) > 0)  # min_dt: never a zero covariance


def test_gates_and_hungarian_beat_greedy_on_crossing_pairs():
    T = np.stack([np.eye(4), np.eye(4)])
    T[1, 0, 3] = 0.04
    meas = np.stack([np.eye(4), np.eye(4), np.eye(4)])
    meas[0, 0, 3] = 0.025
    meas[1, 0, 3] = -0.01
    meas[2, 0, 3] = 0.5  # outside the 100 mm gate
    info = np.stack([np.eye(6)] * 3)
    cost = gated_costs(T, meas, info, 0.1, math.radians(10))
    assert np.isinf(cost[2]).all()
    assert sorted(assign(cost, "hungarian")) == [(0, 1), (1, 0)]
    assert len(assign(cost, "greedy")) == 2


def test_rotation_gate_rejects_flip():
    T = np.eye(4)[None]
    flip = se3_exp(np.r_[0, 0, math.pi, 0, 0, 0])[None]
    assert np.isinf(gated_costs(T, flip, np.eye(6)[None], 0.1, math.radians(10))).all()


def test_suppression_keeps_most_confident_close_same_label_track():
    ids = np.array([1, 1, 1, 2])
    pos = np.array([[0, 0, 0], [0.01, 0, 0], [0.5, 0, 0], [0, 0, 0]], float)
    scores = np.array([0.5, 0.9, 0.4, 0.1])
    keep = suppress(ids, pos, scores, np.array([True, True, True, True]), {1: 0.05, 2: 0.05})
    assert keep.tolist() == [False, True, True, True]
    assert confidence_score(1e-6, 1e-6, 1e-5, 1e-5) > confidence_score(2e-6, 1e-6, 1e-5, 1e-5)


def test_covariance_yaml_roundtrip_and_unknown_key(tmp_path):
    p = tmp_path / "cov.yaml"
    cfg = CovarianceConfig(xy_a=1e-3)
    save_covariance_yaml(p, cfg)
    assert load_covariance_yaml(p) == cfg
    p.write_text("xy_a: 1.0\nfoo: 2\n")
    with pytest.raises(ConfigError, match="foo"):
        load_covariance_yaml(p)
