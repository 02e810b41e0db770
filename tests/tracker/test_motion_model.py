"""The constant-velocity model (GTSAM's WNOA prior on Pose3 + body twist): constant-twist motion, covariance."""

import dataclasses
import math

import gtsam
import numpy as np

from posecore.geometry import se3_exp
from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import load_preset
from tracker.graph import SmootherGraph, V, X, make_graph
from tracker.motion_models.const_velocity import integration_noise, velocity_noise
from tracker.tracker import Tracker

FPS = 30.0
TWIST = np.r_[0.4, -0.2, 0.5, 0.12, -0.05, 0.08]  # body twist [omega; v]: rad/s, m/s (a screw motion)


def _rot_err_deg(A: np.ndarray, B: np.ndarray) -> float:
    R = A[:3, :3].T @ B[:3, :3]
    return math.degrees(math.acos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def _cv_config(q: float = 0.01):
    cfg = load_preset("const-velocity-recall")
    return dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion, accel_noise_t=q, accel_noise_r=q))


def test_motion_factor_is_exact_for_a_constant_twist_and_has_the_integrated_covariance():
    cfg = _cv_config(0.1)
    g = SmootherGraph(cfg, 0.0, np.eye(4), np.eye(6) * 1e-4)
    dt = 0.05
    (f,) = g._motion_factors(1, dt, g.estimate.cov)  # a reference far from the conditioning floor
    T0 = pose((0.1, -0.2, 0.7), (0.3, 0.1, -0.2))
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3(T0))
    values.insert(V(0), TWIST)
    values.insert(X(1), gtsam.Pose3(T0 @ se3_exp(TWIST * dt)))
    values.insert(V(1), TWIST)
    assert np.abs(f.unwhitenedError(values)).max() < 1e-12
    # covariance [Q dt^3/3, Q dt^2/2; Q dt^2/2, Q dt]: pose block = integration_noise, twist block = velocity_noise
    R = f.noiseModel().R()
    cov = np.linalg.inv(R.T @ R)
    assert np.allclose(cov[:6, :6], integration_noise(cfg.motion, dt), rtol=1e-6)
    assert np.allclose(cov[6:, 6:], velocity_noise(cfg.motion, dt), rtol=1e-6)
    assert np.allclose(cov[:6, 6:], np.diag(np.diag(velocity_noise(cfg.motion, dt))) * dt / 2.0, rtol=1e-6)


def test_constant_velocity_follows_a_constant_twist_linear_and_angular():
    rng = np.random.default_rng(11)
    tr = Tracker(_cv_config(0.01), RADIUS)
    T0 = pose((-0.1, 0.05, 0.7), (0.2, -0.1, 0.3))

    def truth(t):
        return T0 @ se3_exp(TWIST * t)

    for k in range(90):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(truth(k / FPS), 40000.0, rng))])
    (s,) = tr.predict(89 / FPS)
    assert tr.stats["tracks_created"] == 1
    assert np.abs(s.twist[:3] - TWIST[:3]).max() < 0.1  # angular velocity, rad/s
    assert np.abs(s.twist[3:] - TWIST[3:]).max() < 0.04  # linear velocity, m/s (z noise 12 mm per frame)
    # extrapolation follows the screw: 0.5 s ahead (0.35 rad and 7 cm of motion)
    (p,) = tr.predict(89 / FPS + 0.5)
    assert np.linalg.norm(p.T_wo[:3, 3] - truth(89 / FPS + 0.5)[:3, 3]) < 0.015
    assert _rot_err_deg(p.T_wo, truth(89 / FPS + 0.5)) < 3.0
    # the constant-pose model would be far off
    assert np.linalg.norm(s.T_wo[:3, 3] - truth(89 / FPS + 0.5)[:3, 3]) > 0.05


def test_constant_velocity_covariance_grows_while_unseen_and_shrinks_when_seen():
    rng = np.random.default_rng(12)
    tr = Tracker(_cv_config(0.1), RADIUS)
    for k in range(40):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(pose() @ se3_exp(TWIST * k / FPS), 40000.0, rng))])
    t_last = 39 / FPS
    states = [tr.predict(t_last + dt)[0] for dt in (0.0, 0.1, 0.3, 0.9)]
    for a, b in zip(states, states[1:], strict=False):
        assert b.vol_t > a.vol_t and b.vol_r > a.vol_r
        assert np.all(np.linalg.eigvalsh(b.cov - a.cov) > -1e-15)  # grows in every direction
    for k in range(40, 55):  # unseen frames: the published state does not change, predict keeps growing
        tr.update(k / FPS, np.eye(4), [])
    unseen = tr.predict(55 / FPS)[0].vol_t
    assert unseen > states[0].vol_t
    tr.update(55 / FPS, np.eye(4), [det(1, noisy(pose() @ se3_exp(TWIST * 55 / FPS), 40000.0, rng))])
    assert tr.stats["tracks_created"] == 1  # re-associated after 0.5 s unseen
    assert tr.predict(55 / FPS)[0].vol_t < unseen


def test_window_stays_bounded_with_the_newest_state_marginal_and_after_reseed():
    cfg = _cv_config(0.1)
    cfg = dataclasses.replace(cfg, graph=dataclasses.replace(cfg.graph, horizon=10, reseed_every=50))
    rng = np.random.default_rng(13)
    cov = np.diag([1e-3] * 3 + [1e-5] * 3)
    g = make_graph(cfg, 0.0, pose(), cov, phase=3)
    for k in range(1, 130):
        g.add(k / FPS, noisy(pose() @ se3_exp(TWIST * k / FPS), 40000.0, rng), cov)
        assert len(g.window) <= 10
        assert g.isam.getLinearizationPoint().size() <= 2 * 10
    e = g.estimate
    assert np.linalg.norm(e.T_wo[:3, 3] - (pose() @ se3_exp(TWIST * 129 / FPS))[:3, 3]) < 0.02
    assert np.all(np.linalg.eigvalsh(e.cov) > 0) and np.all(np.linalg.eigvalsh(e.cov_twist) > 0)
    # the newest state's marginal equals a batch solve's (up to the linearisation point)
    marg = gtsam.Marginals(g.isam.getFactorsUnsafe(), g.isam.calculateEstimate())
    for key, cov_isam in ((X(g.k), e.cov), (V(g.k), e.cov_twist)):
        cov_batch = marg.marginalCovariance(key)
        s = np.sqrt(np.diag(cov_batch))
        assert np.allclose(np.diag(cov_isam), np.diag(cov_batch), rtol=1e-2)
        assert np.abs((cov_isam - cov_batch) / np.outer(s, s)).max() < 0.05


def test_short_window_constant_velocity_without_marginalisation_follows_the_twist():
    cfg = _cv_config(0.01)
    cfg = dataclasses.replace(cfg, graph=dataclasses.replace(cfg.graph, horizon=8, marginalize=False))
    rng = np.random.default_rng(14)
    tr = Tracker(cfg, RADIUS)
    for k in range(40):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(pose() @ se3_exp(TWIST * k / FPS), 40000.0, rng))])
    (s,) = tr.predict(39 / FPS)
    assert tr.stats["tracks_created"] == 1
    assert np.linalg.norm(s.T_wo[:3, 3] - (pose() @ se3_exp(TWIST * 39 / FPS))[:3, 3]) < 0.02
    assert np.all(np.isfinite(s.twist)) and np.all(np.linalg.eigvalsh(s.cov) > 0)


def test_gtsam_failures_become_graph_errors_and_reset_only_that_track(monkeypatch):
    from tracker.graph import GraphError

    cfg = load_preset("const-velocity-recall")
    for bad in (np.zeros((6, 6)), np.full((6, 6), np.nan), -np.eye(6)):
        for marginalize in (True, False):
            c = dataclasses.replace(cfg, graph=dataclasses.replace(cfg.graph, marginalize=marginalize))
            g = make_graph(c, 0.0, pose(), np.eye(6) * 1e-4)
            try:
                g.add(1 / FPS, pose(), bad)
            except GraphError:
                pass
            else:  # pragma: no cover - a GTSAM that accepts these must at least give finite numbers
                assert np.all(np.isfinite(g.estimate.cov))
    rng = np.random.default_rng(15)
    tr = Tracker(cfg, RADIUS)
    A, B = pose((-0.15, 0, 0.7)), pose((0.15, 0, 0.7))
    for k in range(20):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(A, 40000.0, rng)), det(2, noisy(B, 40000.0, rng))])
    good = {s.obj_id: s for s in tr.predict(19 / FPS)}
    real_prepare = SmootherGraph._prepare  # what add and the tracker's add_many build a new state with

    def failing_for_label_1(self, t, T_wo, cov):  # GTSAM fails on the track at x < 0 only
        if T_wo[0, 3] < 0:
            return real_prepare(self, t, T_wo, np.zeros((6, 6)))
        return real_prepare(self, t, T_wo, cov)

    monkeypatch.setattr(SmootherGraph, "_prepare", failing_for_label_1)
    tr.update(20 / FPS, np.eye(4), [det(1, noisy(A, 40000.0, rng)), det(2, noisy(B, 40000.0, rng))])
    assert tr.stats["graph_failures_track_reset"] == 1
    after = {s.obj_id: s for s in tr.predict(20 / FPS)}
    assert after[1].n_meas == 1  # that track was restarted from this measurement
    assert after[2].n_meas == good[2].n_meas + 1  # the other track is unharmed
    assert np.linalg.norm(after[2].T_wo[:3, 3] - B[:3, 3]) < 0.01
