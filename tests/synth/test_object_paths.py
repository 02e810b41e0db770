"""DMP object paths: C1 (and C2 with the blend) at waypoints, inside the workspace, deterministic per seed."""

import numpy as np
import pytest

from posecore.geometry import matrix_to_quat_wxyz, quat_conj_wxyz, quat_mul_wxyz, quat_to_rotvec_wxyz, rotation_angle
from synth.config import DmpConfig
from synth.motion.object_paths import (
    dmp_object_path,
    dmp_object_trajectory,
    waypoint_velocity_changes,
)

WS = np.array([[-0.2, -0.2, 0.3], [0.2, 0.2, 0.7]])


def test_deterministic_and_shapes():
    a = dmp_object_trajectory(np.random.default_rng(5), 100, 30.0, WS)
    b = dmp_object_trajectory(np.random.default_rng(5), 100, 30.0, WS)
    c = dmp_object_trajectory(np.random.default_rng(6), 100, 30.0, WS)
    assert a[0].shape == (100, 4, 4) and a[1].shape == (100, 6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.allclose(a[0], c[0])
    R = a[0][:, :3, :3]
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-9)


def test_c1_at_waypoints_and_in_workspace():
    cfg = DmpConfig(segment_s=1.0, max_speed=0.3, max_angular_speed=1.0)  # 4 short segments, fast waypoints
    path = dmp_object_path(np.random.default_rng(1), 4.0, WS, cfg)
    assert len(path.segments) == 4
    for k in range(1, len(path.segments)):
        prev, nxt = path.segments[k - 1], path.segments[k]
        # pose and velocity exactly continuous (world-frame velocities)
        assert np.allclose(prev.p[-1], nxt.p[0], atol=1e-10)
        assert prev.q[-1] @ nxt.q[0] > 1 - 1e-12  # same quaternion, same sign
        assert np.allclose(prev.v[-1], nxt.v[0], atol=1e-9) and np.allclose(prev.omega[-1], nxt.omega[0], atol=1e-9)
    # finite-difference velocity across a waypoint (1 ms either side) vs inside a segment: no jump
    h = 1e-3
    for tw in path.waypoint_times[1:-1]:
        T, _ = path.at(np.array([tw - 2 * h, tw - h, tw, tw + h, tw + 2 * h]))
        v = np.diff(T[:, :3, 3], axis=0) / h
        assert np.abs(np.diff(v, axis=0)).max() < 0.5  # |a| h with |a| < 500 m/s^2: no velocity step
        qs = matrix_to_quat_wxyz(T[:, :3, :3])
        qs *= np.sign(np.sum(qs * qs[2], axis=1))[:, None]
        w = np.stack([quat_to_rotvec_wxyz(quat_mul_wxyz(qs[i + 1], quat_conj_wxyz(qs[i]))) / h for i in range(4)])
        assert np.abs(np.diff(w, axis=0)).max() < 1.0
    # waypoint poses are hit
    T, _ = path.at(path.waypoint_times)
    assert np.allclose(T[:, :3, 3], path.waypoints[:, :3, 3], atol=1e-9)
    assert rotation_angle(np.swapaxes(T[:, :3, :3], 1, 2) @ path.waypoints[:, :3, :3]).max() < 1e-6
    # positions stay within the box up to the margin
    p = np.concatenate([s.p for s in path.segments])
    assert np.all(p >= WS[0] - cfg.margin - 1e-9) and np.all(p <= WS[1] + cfg.margin + 1e-9)


def test_twists_match_finite_differences():
    T, tw = dmp_object_trajectory(np.random.default_rng(2), 61, 30.0, WS, DmpConfig(position_scale=0.05,
                                                                                       rotation_scale=0.05))
    # body-frame linear velocity: R^T dp/dt; compare centrally at 30 fps (smooth, slow settings)
    dp = (T[2:, :3, 3] - T[:-2, :3, 3]) * 15.0
    v_b = np.einsum("nji,nj->ni", T[1:-1, :3, :3], dp)
    assert np.median(np.abs(v_b - tw[1:-1, 3:])) < 0.05


def test_bounded_waypoint_rotation_limits_the_turn_between_waypoints():
    from synth.motion.object_paths import dmp_object_path

    ws = [[-0.2, -0.2, 0.3], [0.2, 0.2, 0.7]]
    path = dmp_object_path(np.random.default_rng(3), 6.0, ws,
                           DmpConfig(segment_s=1.0, max_waypoint_rotation_deg=30.0))
    R = path.waypoints[:, :3, :3]
    angles = [np.degrees(np.arccos(np.clip((np.trace(R[k].T @ R[k + 1]) - 1) / 2, -1, 1))) for k in range(len(R) - 1)]
    assert max(angles) <= 30.0 + 1e-6
    free = dmp_object_path(np.random.default_rng(3), 6.0, ws, DmpConfig(segment_s=1.0))
    Rf = free.waypoints[:, :3, :3]
    assert max(np.degrees(np.arccos(np.clip((np.trace(Rf[k].T @ Rf[k + 1]) - 1) / 2, -1, 1)))
               for k in range(len(Rf) - 1)) > 30.0


PAPER_WEIGHTS = dict(weight_scale=500.0, position_scale=0.25, rotation_scale=1.0, max_waypoint_rotation_deg=180.0,
                     max_speed=0.03, max_angular_speed=0.1)
PAPER_BOX = np.array([[-0.25, -0.25, 0.3], [0.25, 0.25, 0.8]])


def test_c2_at_waypoints():
    """Each segment starts with the acceleration the previous one ended with (1 ms finite differences)."""
    path = dmp_object_path(np.random.default_rng(1), 4.0, WS, DmpConfig(**PAPER_WEIGHTS))
    plain = dmp_object_path(np.random.default_rng(1), 4.0, WS, DmpConfig(**PAPER_WEIGHTS, blend=0.0))
    for k in range(1, len(path.segments)):
        for p in (path, plain):
            prev, nxt = p.segments[k - 1], p.segments[k]
            h = nxt.t[1] - nxt.t[0]
            # one-sided second-order differences: accelerations at the end of prev and the start of nxt
            a_prev, wd_prev = (np.gradient(x[-3:], h, axis=0, edge_order=2)[-1] for x in (prev.v, prev.omega))
            a_next, wd_next = (np.gradient(x[:3], h, axis=0, edge_order=2)[0] for x in (nxt.v, nxt.omega))
            jump, jump_w = np.linalg.norm(a_next - a_prev), np.linalg.norm(wd_next - wd_prev)
            if p is path:
                assert jump < 0.05 and jump_w < 0.2  # vs the kick below; O(h^2) of the differences
                assert np.allclose(prev.a_end, a_prev, atol=1e-3)
                assert np.allclose(prev.omega_dot_end, wd_prev, atol=1e-3)
            else:  # without the blend: the DMP's kick, tens of m/s^2 and hundreds of rad/s^2
                assert jump > 10.0 and jump_w > 100.0
        # boundary states stay exact
        assert np.allclose(prev.p[-1], nxt.p[0], atol=1e-10) and prev.q[-1] @ nxt.q[0] > 1 - 1e-12
        assert np.allclose(prev.v[-1], nxt.v[0], atol=1e-9) and np.allclose(prev.omega[-1], nxt.omega[0], atol=1e-9)


@pytest.mark.parametrize("segment_s", [1.0, 200.0 / 30.0])
def test_no_velocity_kick_at_waypoint_frames(segment_s):
    """At 30 fps, the frame-to-frame velocity change at the waypoint frames is at most 2x its mid-segment median
    (the plain DMP segments: 8-25x), pooled over a few paths with the paper's weights."""
    ratios = {}
    for blend in (DmpConfig.blend, 0.0):
        cfg = DmpConfig(segment_s=segment_s, blend=blend, **PAPER_WEIGHTS)
        pooled = {}
        for seed in range(3):
            ch = waypoint_velocity_changes(dmp_object_path(np.random.default_rng(seed), 3 * segment_s, PAPER_BOX,
                                                           cfg), 30.0)
            for key, val in ch.items():
                pooled.setdefault(key, []).append(val)
        for kind in ("linear", "angular"):
            wp, mid = np.concatenate(pooled[f"{kind}_waypoint"]), np.median(np.concatenate(pooled[f"{kind}_mid"]))
            assert len(wp) == 6
            ratios[blend, kind] = (np.median(wp) / mid, wp.max() / mid)
    for kind in ("linear", "angular"):
        assert ratios[DmpConfig.blend, kind][0] <= 2.0 and ratios[DmpConfig.blend, kind][1] <= 3.0
        assert ratios[0.0, kind][0] > 5.0  # the measure sees the kick
