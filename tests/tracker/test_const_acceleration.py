"""The constant-acceleration model (white noise on jerk; twist and twist rate in the state): its factor is exact
for the closed-form motion with correct Jacobians, its extrapolation is the closed form, and it follows an
accelerating target with less lag than constant velocity (real GTSAM throughout)."""

import dataclasses

import gtsam
import numpy as np
import pytest
from pydantic import ValidationError

from posecore.geometry import se3_exp
from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import load_preset
from tracker.graph import SmootherGraph, make_graph
from tracker.motion_models import MOTION_MODELS, motion_model
from tracker.motion_models.const_acceleration import wnoj_covariance, wnoj_psd
from tracker.tracker import Tracker

FPS = 30.0
V0 = np.r_[0.3, -0.2, 0.4, 0.10, -0.05, 0.08]  # body twist [omega; v] (rad/s, m/s)
A0 = np.r_[-0.5, 0.3, 0.2, 0.40, 0.25, -0.30]  # its rate (rad/s^2, m/s^2)


def _config(model: str, marginalize: bool = True):
    cfg = load_preset("const-velocity-recall")
    return dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion, model=model),
                               graph=dataclasses.replace(cfg.graph, marginalize=marginalize))


def _factor_and_values(dt: float, v2: np.ndarray, a2: np.ndarray):
    cfg = _config("constant_acceleration")
    g = SmootherGraph(cfg, 0.0, np.eye(4), np.eye(6) * 1e-4)
    (f,) = g._motion_factors(1, dt, g.estimate.cov)
    x1 = pose((0.1, -0.2, 0.7), (0.3, 0.1, -0.2))
    xi = V0 * dt + A0 * dt * dt / 2
    values = gtsam.Values()
    for key, v in zip(g.model.keys(0) + g.model.keys(1),
                      (gtsam.Pose3(x1), V0, A0, gtsam.Pose3(x1 @ se3_exp(xi)), v2, a2), strict=True):
        values.insert(key, v)
    return cfg, g, f, values, xi


def test_factor_is_exact_for_the_closed_form_motion_and_has_the_jerk_covariance():
    dt = 0.05
    xi = V0 * dt + A0 * dt * dt / 2
    v2 = gtsam.Pose3.ExpmapDerivative(xi) @ (V0 + A0 * dt)  # J_r(xi) (V + A dt): the twist of the local variable
    cfg, _, f, values, _ = _factor_and_values(dt, v2, A0)
    assert np.abs(f.unwhitenedError(values)).max() < 1e-12
    R = f.noiseModel().R()
    cov = np.linalg.inv(R.T @ R)
    q = np.diag(wnoj_psd(cfg.motion))
    assert np.allclose(cov, wnoj_covariance(wnoj_psd(cfg.motion), dt), rtol=1e-6)
    assert np.allclose(cov[:6, :6], q * dt**5 / 20, rtol=1e-6) and np.allclose(cov[12:, 12:], q * dt, rtol=1e-6)


def test_factor_jacobians_match_numerical_derivatives():
    dt = 0.1
    rng = np.random.default_rng(3)
    _, g, f, values, _ = _factor_and_values(dt, V0 + rng.normal(size=6) * 0.1, A0 + rng.normal(size=6) * 0.1)
    lin = f.linearize(values)
    A_an = lin.jacobian()[0]  # whitened, all six variables side by side
    keys = list(g.model.keys(0) + g.model.keys(1))
    e0 = f.whitenedError(values)
    h = 1e-7
    cols = []
    for key in keys:
        for i in range(6):
            step = np.zeros(6)
            step[i] = h
            d = gtsam.VectorValues()
            for other in keys:
                d.insert(other, step if other == key else np.zeros(6))
            cols.append((f.whitenedError(values.retract(d)) - e0) / h)
    A_num = np.stack(cols, axis=1)
    order = [list(lin.keys()).index(k) for k in keys]  # the linear factor's key order
    A_an = np.hstack([A_an[:, 6 * j:6 * j + 6] for j in order])
    assert np.allclose(A_an, A_num, atol=1e-5 * np.abs(A_num).max())


def test_extrapolation_is_the_closed_form():
    model = motion_model(_config("constant_acceleration").motion)
    rng = np.random.default_rng(5)
    T = pose((0.2, 0.1, 0.8), (0.1, -0.4, 0.2))
    B = rng.normal(size=(6, 6)) * 0.01
    cov, cov_v, cov_a = B @ B.T + np.eye(6) * 1e-6, np.eye(6) * 1e-3, np.eye(6) * 4e-2
    state = {"twist": V0, "cov_twist": cov_v, "twist_rate": A0, "cov_twist_rate": cov_a}
    q = wnoj_psd(model.cfg)
    for dt in (0.0, 0.02, 0.5):
        want_T = T @ se3_exp(V0 * dt + A0 * dt * dt / 2)
        assert np.allclose(model.extrapolate_pose(T, state, dt), want_T, atol=1e-12)
        want_cov = cov + cov_v * dt**2 + cov_a * dt**4 / 4 + np.diag(q) * dt**5 / 20
        assert np.allclose(model.extrapolate_cov(cov, state, dt), want_cov, rtol=1e-12, atol=1e-20)
        v, a = model.extrapolate_derivatives((V0, A0), dt)
        assert np.allclose(v, V0 + A0 * dt) and np.array_equal(a, A0)


def _lag(model: str, marginalize: bool = True) -> float:
    """Mean position error (m) over the last second of a 3 s target accelerating along a straight line
    (0.4 m/s^2, from 0.1 m/s) and spinning up about a fixed axis (1 rad/s^2): translation and rotation commute,
    so the truth is the closed form. The state is read at each measurement time."""
    rng = np.random.default_rng(7)
    tr = Tracker(_config(model, marginalize), RADIUS)
    T0 = pose((-0.3, 0.0, 0.8), (0.2, 0.1, 0.0))
    errs = []
    for k in range(90):
        t = k / FPS
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ se3_exp(np.r_[0, 0, 0.5 * t * t, 0, 0, 0])[:3, :3]
        T[:3, 3] = T0[:3, 3] + np.r_[1.0, 0.0, 0.0] * (0.1 * t + 0.2 * t * t)
        tr.update(t, np.eye(4), [det(1, noisy(T, 40000.0, rng))])
        (s,) = tr.predict(t)
        if k >= 60:
            errs.append(np.linalg.norm(s.T_wo[:3, 3] - T[:3, 3]))
    return float(np.mean(errs))


def test_an_accelerating_target_is_tracked_with_less_lag_than_with_constant_velocity():
    lag_cv, lag_ca = _lag("constant_velocity"), _lag("constant_acceleration")
    assert lag_ca < 0.7 * lag_cv, (lag_ca, lag_cv)


def test_short_window_constant_acceleration_tracks_too():
    """WindowGraph (batch, no marginalisation) with the model's priors and factors."""
    assert _lag("constant_acceleration", marginalize=False) < 0.01


def test_the_registry_names_every_model_and_the_config_accepts_only_those():
    assert set(MOTION_MODELS) == {"constant_pose", "constant_velocity", "constant_acceleration"}
    for name, cls in MOTION_MODELS.items():
        cfg = _config(name)
        assert type(motion_model(cfg.motion)) is cls and cls.name == name
        g = make_graph(cfg, 0.0, np.eye(4), np.eye(6) * 1e-4)
        assert set(g.estimate.motion) == {f for f, _ in cls.snapshot_fields()}
    with pytest.raises(ValidationError, match="constant_acceleration"):  # replace() re-checks the choice
        _config("constant_jerk")


def test_config_choice_names_exactly_the_registered_models():
    import typing

    from tracker.config import MotionModelName
    from tracker.motion_models import MOTION_MODELS

    assert set(typing.get_args(MotionModelName)) == set(MOTION_MODELS)


def test_model_keys_are_gtsam_symbols():
    import gtsam

    for name, cls in MOTION_MODELS.items():
        model = cls(_config(name).motion)
        for k in (0, 1, 12345):
            assert model.keys(k) == (gtsam.symbol("x", k),) + tuple(gtsam.symbol(c, k) for c in cls.symbols)
