"""The factor graph stays well-posed for any positive time step and any range: a 1 kHz stream tracks as well as
a 30 Hz one, jittered sub-millisecond steps and a far object cause no GTSAM failure (real GTSAM throughout)."""

import dataclasses
import math

import numpy as np
import pytest

from posecore.geometry import se3_exp
from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import MotionConfig, load_preset
from tracker.covariance import measurement_cov, world_measurement_cov
from tracker.motion import MAX_MOTION_STIFFNESS
from tracker.motion_models.const_pose import conditioned_pose_noise, pose_noise
from tracker.motion_models.const_velocity import conditioned_wnoa_psd, wnoa_psd
from tracker.tracker import Tracker

TWIST = np.r_[0.0, 0.0, 0.3, 0.15, 0.0, 0.0]  # 0.3 rad/s about z, 0.15 m/s along x (body frame)
T0 = pose((0.05, -0.03, 0.6), (0.2, 0.1, -0.3))
N_PX = 10000.0  # rotation sigma 0.1 rad: before the floor, every 1 kHz stream of it reset its track


def _wide_gates(preset: str, **tracks):
    """The preset with gates wide enough that association is not what is tested."""
    cfg = load_preset(preset)
    return dataclasses.replace(cfg, association=dataclasses.replace(cfg.association, gate_t=0.5, gate_r_deg=60.0),
                               tracks=dataclasses.replace(cfg.tracks, **tracks))


def _graph_failures(tr: Tracker) -> dict:
    return {k: v for k, v in tr.stats.items() if k.startswith("graph_failures")}


def _final_error(preset: str, fps: float, seed: int, moving: bool, span: float = 0.5) -> tuple[float, float]:
    tr = Tracker(_wide_gates(preset), RADIUS)
    rng = np.random.default_rng(seed)
    n = int(round(span * fps)) + 1

    def truth(t):
        return T0 @ se3_exp(TWIST * t) if moving else T0

    for k in range(n):
        tr.update(k / fps, np.eye(4), [det(1, noisy(truth(k / fps), N_PX, rng), N_PX)])
    assert _graph_failures(tr) == {} and tr.stats["tracks_created"] == 1, tr.stats
    (s,) = tr.predict(span)
    assert s.n_meas == n
    T = truth(span)
    R = s.T_wo[:3, :3].T @ T[:3, :3]
    return float(np.linalg.norm(s.T_wo[:3, 3] - T[:3, 3])), math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1))


@pytest.mark.parametrize(("preset", "moving"), [("const-pose-recall", False), ("const-velocity-recall", True)])
def test_1khz_stream_tracks_as_well_as_30hz(preset, moving):
    """Same object, same noise, same 0.5 s: no failed update, no reset, and the final error at 1 kHz (mean of
    three seeds) no worse than at 30 Hz."""
    err = {fps: np.mean([_final_error(preset, fps, seed, moving) for seed in range(3)], axis=0)
           for fps in (30.0, 1000.0)}
    assert err[1000.0][0] <= err[30.0][0] and err[1000.0][1] <= err[30.0][1], err


@pytest.mark.parametrize("preset", ["const-pose-recall", "const-velocity-recall", "short-horizon"])
def test_any_positive_time_step_is_well_posed(preset):
    rng = np.random.default_rng(3)
    tr = Tracker(_wide_gates(preset), RADIUS)
    t = 0.0
    for _ in range(300):
        t += 10.0 ** rng.uniform(-6.0, -1.3)  # steps from 1 us to 50 ms
        tr.update(t, np.eye(4), [det(1, noisy(T0, N_PX, rng), N_PX)])
    assert _graph_failures(tr) == {} and tr.stats["tracks_created"] == 1
    (s,) = tr.predict(t)
    assert s.n_meas == 300 and np.linalg.norm(s.T_wo[:3, 3] - T0[:3, 3]) < 0.02


def test_far_object_is_tracked_when_allowed_and_refused_by_default():
    far = pose((0.5, -0.2, 500.0), (0.2, 0.1, -0.3))
    rng = np.random.default_rng(4)
    allowed = Tracker(_wide_gates("const-pose-recall", max_range=1000.0), RADIUS)
    default = Tracker(load_preset("const-pose-recall"), RADIUS)
    for k in range(60):
        z = [det(1, noisy(far, 40000.0, rng))]
        allowed.update(k / 30.0, np.eye(4), z)
        default.update(k / 30.0, np.eye(4), z)
    assert _graph_failures(allowed) == {} and allowed.stats["tracks_created"] == 1
    (s,) = allowed.predict(2.0)
    assert s.n_meas == 60 and np.linalg.norm(s.T_wo[:3, 3] - far[:3, 3]) < 0.05
    assert default.stats["rejected_detection_beyond_max_range"] == 60 and default.n_tracks == 0


def _worst_30hz_reference() -> np.ndarray:
    """The loosest measurement the shipped presets see: no visible pixel, camera noise included."""
    cfg = load_preset("const-pose-recall")
    T_co = pose((0.1, 0.1, 2.0), (0.3, -0.2, 0.1))
    cam = np.diag([cfg.camera.sigma_r**2] * 3 + [cfg.camera.sigma_t**2] * 3)
    return world_measurement_cov(T_co, measurement_cov(T_co, 0.0, cfg.covariance), cam)


@pytest.mark.parametrize("preset", ["const-pose-recall", "const-pose-precision", "const-velocity-recall",
                                    "const-velocity-precision"])
def test_floor_never_binds_at_30hz_with_the_shipped_presets(preset):
    m = load_preset(preset).motion
    ref = _worst_30hz_reference()
    cov, bound = conditioned_pose_noise(m, 1 / 30, ref)
    psd, bound_cv = conditioned_wnoa_psd(m, 1 / 30, ref)
    assert not bound and np.array_equal(cov, pose_noise(m, 1 / 30))
    assert not bound_cv and np.array_equal(psd, wnoa_psd(m))


@pytest.mark.parametrize("dt", [1e-9, 1e-4, 1e-3, 5e-3])
def test_floor_keeps_every_motion_factor_within_the_stiffness_bound(dt):
    m = MotionConfig()
    rng = np.random.default_rng(int(-math.log10(dt)))
    for _ in range(20):
        A = rng.normal(size=(6, 6)) * 10.0 ** rng.uniform(-4, -1)
        ref = A @ A.T + np.eye(6) * 1e-12
        lam_r, lam_t = np.linalg.eigvalsh(ref[:3, :3])[-1], np.linalg.eigvalsh(ref[3:, 3:])[-1]
        cov, bound = conditioned_pose_noise(m, dt, ref)
        q = np.diag(cov)
        assert q[:3].min() * MAX_MOTION_STIFFNESS >= lam_r * (1 - 1e-12)
        assert q[3:].min() * MAX_MOTION_STIFFNESS >= lam_t * (1 - 1e-12)
        assert np.all(q >= np.diag(pose_noise(m, dt)))  # only ever loosened
        assert bound == (not np.array_equal(cov, pose_noise(m, max(dt, m.min_dt))))
        psd, _ = conditioned_wnoa_psd(m, dt, ref)
        stiffest = psd * max(dt, m.min_dt) ** 3 / 12.0  # pose given twist, the tightest direction
        assert stiffest[:3].min() * MAX_MOTION_STIFFNESS >= lam_r * (1 - 1e-12)
        assert stiffest[3:].min() * MAX_MOTION_STIFFNESS >= lam_t * (1 - 1e-12)
        assert np.all(psd >= wnoa_psd(m))
