"""Behaviour of the online tracker on synthetic streams with the paper's measurement noise (real GTSAM)."""

import dataclasses
import math
import threading

import numpy as np
import pytest

from posecore.geometry import se3_exp
from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import load_preset
from tracker.tracker import Tracker

FPS = 30.0


def static_run(preset="const-pose-recall", n=60, seed=0, n_px=40000.0):
    rng = np.random.default_rng(seed)
    tr = Tracker(load_preset(preset), RADIUS)
    T_wo = pose((0.05, -0.03, 0.6), (0.2, 0.1, -0.3))
    errs = []
    for k in range(n):
        T_wc = np.eye(4)
        z = noisy(T_wo, n_px, rng)
        errs.append(np.linalg.norm(z[:3, 3] - T_wo[:3, 3]))
        tr.update(k / FPS, T_wc, [det(1, z, n_px)])
    return tr, T_wo, np.array(errs)


# the authors' parameters: the tuned presets change with every `make experiments` (const-velocity-recall is tuned
# on moving objects)
@pytest.mark.parametrize("preset", ["authors-const-pose-recall", "authors-const-velocity-recall"])
def test_static_object_converges_well_below_measurement_error(preset):
    tr, T_wo, errs = static_run(preset)
    (s,) = tr.predict(59 / FPS)
    err = np.linalg.norm(s.T_wo[:3, 3] - T_wo[:3, 3])
    assert err < 0.35 * np.mean(errs)
    assert s.valid and tr.stats["tracks_created"] == 1


def test_covariance_shrinks_with_measurements_and_grows_while_unseen():
    rng = np.random.default_rng(1)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    T_wo = pose()
    vols = []
    for k in range(10):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(T_wo, 40000.0, rng))])
        vols.append(tr.predict(k / FPS)[0].vol_t)
    assert all(b < a for a, b in zip(vols, vols[1:], strict=False))
    later = [tr.predict(9 / FPS + dt)[0].vol_t for dt in (0.0, 0.3, 0.9)]
    assert later[0] < later[1] < later[2]


def moving_truth(k):
    """Object moving at 0.15 m/s along x and 0.3 rad/s about its z axis."""
    return pose((-0.1, 0.0, 0.6)) @ se3_exp(np.r_[0, 0, 0.3, 0.15, 0, 0] * k / FPS)


def test_constant_velocity_follows_through_one_second_occlusion():
    rng = np.random.default_rng(2)
    cfg = load_preset("const-velocity-recall")
    # a truly constant-velocity target: a smaller velocity random walk than the preset's (tuned for DMP motion)
    cfg = dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion, accel_noise_t=0.01, accel_noise_r=0.01))
    tr = Tracker(cfg, RADIUS)
    for k in range(60):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(moving_truth(k), 40000.0, rng))])
    for k in range(60, 89):  # occluded for 1 s: empty frames
        tr.update(k / FPS, np.eye(4), [])
    (s,) = tr.predict(89 / FPS)
    assert np.linalg.norm(s.T_wo[:3, 3] - moving_truth(89)[:3, 3]) < 0.03  # a few cm after 1 s blind
    tr.update(89 / FPS, np.eye(4), [det(1, noisy(moving_truth(89), 40000.0, rng))])
    assert tr.stats["tracks_created"] == 1 and tr.stats["associated"] == 60  # re-associated after the occlusion


def test_constant_pose_does_not_extrapolate():
    rng = np.random.default_rng(3)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    for k in range(30):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(moving_truth(k), 40000.0, rng))])
    a = tr.predict(29 / FPS)[0]
    b = tr.predict(29 / FPS + 0.5)[0]
    assert np.allclose(a.T_wo, b.T_wo)
    assert b.vol_t > a.vol_t


def test_two_instances_of_one_object_are_tracked_separately():
    rng = np.random.default_rng(4)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    A, B = pose((-0.15, 0, 0.7)), pose((0.15, 0, 0.7))
    for k in range(30):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(A, 40000.0, rng)), det(1, noisy(B, 40000.0, rng))])
    states = tr.predict(29 / FPS)
    assert len(states) == 2 and all(s.valid for s in states)
    xs = sorted(s.T_wo[0, 3] for s in states)
    assert xs[0] == pytest.approx(-0.15, abs=0.01) and xs[1] == pytest.approx(0.15, abs=0.01)


def test_flip_becomes_second_track_and_confident_one_is_output():
    rng = np.random.default_rng(5)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    T = pose((0, 0, 0.6))
    flip = T @ se3_exp(np.r_[0, 0, math.pi, 0, 0, 0])
    for k in range(40):
        z = noisy(flip if k % 10 == 5 else T, 40000.0, rng)
        tr.update(k / FPS, np.eye(4), [det(1, z)])
    states = tr.predict(39 / FPS)
    assert len(states) == 2 and tr.stats["tracks_created"] == 2
    valid = [s for s in states if s.valid]
    assert len(valid) == 1
    R_err = valid[0].T_wo[:3, :3].T @ T[:3, :3]
    assert math.degrees(math.acos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))) < 3.0
    assert valid[0].n_meas > max(s.n_meas for s in states if not s.valid)


def test_outlier_20cm_away_does_not_move_estimate():
    def run(outlier: bool):
        rng = np.random.default_rng(6)
        tr = Tracker(load_preset("const-pose-recall"), RADIUS)
        T = pose((0, 0, 0.6))
        for k in range(30):
            z = noisy(T, 40000.0, rng)
            if outlier and k == 20:
                z = z.copy()
                z[0, 3] += 0.2
            tr.update(k / FPS, np.eye(4), [det(1, z)])
        return tr
    clean, dirty = run(False), run(True)
    main_dirty = max(dirty.predict(29 / FPS), key=lambda s: s.n_meas)
    (main_clean,) = clean.predict(29 / FPS)
    # the outlier frame lacks one inlier, so compare against the clean error scale, not exactly
    assert np.linalg.norm(main_dirty.T_wo[:3, 3] - main_clean.T_wo[:3, 3]) < 1e-3
    assert dirty.stats["tracks_created"] == 2


def test_unseen_tracks_are_dropped():
    rng = np.random.default_rng(7)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    tr.update(0.0, np.eye(4), [det(1, noisy(pose(), 40000.0, rng))])
    tr.update(0.5, np.eye(4), [])
    assert tr.n_tracks == 1
    tr.update(1.6, np.eye(4), [])
    assert tr.n_tracks == 0 and tr.stats["tracks_dropped"] == 1


def test_moving_camera_gives_the_same_world_estimate():
    rng = np.random.default_rng(8)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    T_wo = pose((0.3, 0.2, 0.1))
    for k in range(30):
        T_wc = se3_exp(np.r_[0.1, -0.2, 0.05 * k / FPS, 0.3, 0.1 + 0.1 * k / FPS, -0.5])
        T_co = np.linalg.inv(T_wc) @ T_wo
        tr.update(k / FPS, T_wc, [det(1, noisy(T_co, 40000.0, rng))])
    (s,) = tr.predict(29 / FPS)
    assert np.linalg.norm(s.T_wo[:3, 3] - T_wo[:3, 3]) < 0.01


@pytest.mark.parametrize("preset", ["short-horizon", "passthrough", "const-velocity-precision"])
def test_other_presets_run(preset):
    tr, T_wo, _ = static_run(preset, n=20)
    states = tr.predict(19 / FPS)
    assert states and all(np.all(np.isfinite(s.T_wo)) for s in states)
    if preset == "passthrough":
        assert len(states) == 1 and states[0].valid


def test_predict_from_another_thread_while_updating():
    rng = np.random.default_rng(9)
    tr = Tracker(load_preset("const-velocity-recall"), RADIUS)
    stop = threading.Event()
    errors, calls = [], [0]

    def loop():
        while not stop.is_set():
            try:
                for s in tr.predict(1.0):
                    assert s.T_wo.shape == (4, 4) and np.all(np.isfinite(s.T_wo)) and np.all(np.isfinite(s.cov))
                calls[0] += 1
            except Exception as exc:  # pragma: no cover - reported below
                errors.append(exc)

    th = threading.Thread(target=loop)
    th.start()
    try:
        for k in range(60):
            tr.update(k / FPS, np.eye(4), [det(1, noisy(moving_truth(k), 40000.0, rng)),
                                           det(2, noisy(pose((0.2, 0, 0.8)), 40000.0, rng))])
    finally:
        stop.set()
        th.join()
    assert not errors and calls[0] > 10
    assert tr.n_tracks == 2
    a = tr.predict(2.0)
    a[0].T_wo[0, 0] = 5.0  # what predict returns cannot corrupt the tracker
    a[0].cov[0, 0] = 5.0
    b = tr.predict(2.0)
    assert b[0].T_wo[0, 0] != 5.0 and b[0].cov[0, 0] != 5.0


@pytest.mark.parametrize("preset", ["const-pose-recall", "short-horizon"])
def test_window_poses_hold_every_state_on_the_horizon_and_later_measurements_improve_the_early_ones(preset):
    # short-horizon forgets what leaves its 3 states (no marginal kept): the states only, no improvement asked
    smoothed = filtered = 0.0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        tr = Tracker(load_preset(preset), RADIUS)
        horizon = tr.config.graph.horizon
        T_wo = pose((0.05, -0.03, 0.6), (0.2, 0.1, -0.3))
        when_new = {}
        for k in range(horizon + 2):
            tr.update(k / FPS, np.eye(4), [det(1, noisy(T_wo, 40000.0, rng), 40000.0)])
            (s,) = tr.predict(k / FPS)
            when_new[k / FPS] = s.T_wo
        ((_, states),) = tr.window_poses().items()
        times = [t for t, _ in states]
        # one state per measurement, the newest `horizon` of them, oldest first; the newest is predict's pose
        assert times == [k / FPS for k in range(2, horizon + 2)]
        np.testing.assert_allclose(states[-1][1], when_new[times[-1]], atol=1e-9)
        smoothed += sum(np.linalg.norm(T[:3, 3] - T_wo[:3, 3]) for _, T in states[:5])
        filtered += sum(np.linalg.norm(when_new[t][:3, 3] - T_wo[:3, 3]) for t in times[:5])
    if tr.config.graph.marginalize:
        # a static object: the early states (3-7 measurements when new), seen again with every later one, are
        # nearer the truth than they were when new (pooled over the seeds: 0.28-0.57 in blocks of 10 seeds)
        assert smoothed < 0.75 * filtered
