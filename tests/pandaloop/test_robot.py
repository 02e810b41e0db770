"""The closed loop with real MuJoCo physics and rendering, real pinocchio and the real tracker, at tiny sizes."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import h5py
import numpy as np
import pytest

from pandaloop.cli import main
from pandaloop.config import ControllerConfig, OccluderConfig, OcclusionPhase, RobotRunConfig, load_run_config
from pandaloop.loop import build_scenario, run_variant
from pandaloop.perception import PoseBuffer
from posecore.errors import ConfigError


def tiny_config(duration: float = 0.5, **kw) -> RobotRunConfig:
    base = load_run_config("panda_tracking")
    cam = replace(base.camera, width=64, height=48, fps=10.0, external_fps=5.0)
    occ = OccluderConfig(phases=(OcclusionPhase(start=0.8, end=1.2, cover=1.0, slide_s=0.1),))
    return replace(base, duration=duration, camera=cam, occluder=occ, video=False, distractors=("Ketchup",), **kw)


def test_pose_buffer_picks_the_pose_of_the_image_time_not_the_arrival_time():
    buf = PoseBuffer(1000)
    for k in range(500):  # 1 kHz encoder poses: x = t
        T = np.eye(4)
        T[0, 3] = k * 1e-3
        buf.push(k * 1e-3, T)
    t_image, latency = 0.2004, 0.15
    stamp, T = buf.at(t_image)
    assert stamp == pytest.approx(0.200)
    assert T[0, 3] == pytest.approx(0.200)
    assert buf.at(t_image + latency)[1][0, 3] != pytest.approx(T[0, 3])
    with pytest.raises(ValueError):
        buf.push(0.1, np.eye(4))


def test_estimates_carry_the_camera_pose_of_their_image_in_the_loop():
    cfg = tiny_config(0.6)
    sc = build_scenario(cfg)
    rec = run_variant(sc, "ground_truth")
    assert rec.estimates
    for e in rec.estimates:
        assert e["t_arrival"] == pytest.approx(e["t_image"] + cfg.estimator.latency)
        assert e["t_pose"] == pytest.approx(e["t_image"], abs=1e-9)
        k = int(round(e["t_image"] * cfg.controller.rate_hz))
        # measured (noisy encoders, calibrated hand-eye) vs true camera at the image time: mm, not the
        # distance the camera moved during the latency
        assert np.linalg.norm(e["T_wc_measured"][:3, 3] - rec.ticks["T_wc"][k, :3, 3]) < 0.01


def test_impedance_controller_converges_to_a_fixed_target_with_the_ground_truth_reference():
    cfg = tiny_config(1.5)
    # a still object: the DMP with zero weights and zero waypoint speeds between equal waypoints
    dmp = replace(cfg.target.dmp, weight_scale=0.0, max_speed=0.0, max_angular_speed=0.0,
                  max_waypoint_rotation_deg=0.0)
    ws = ((0.05, 0.0, 0.25), (0.05, 0.0, 0.25))
    cfg = replace(cfg, target=replace(cfg.target, dmp=dmp, workspace=ws))
    sc = build_scenario(cfg)
    # start 3 cm and ~3 deg off the desired pose: perturb the start joints
    sc.q0 = sc.q0 + np.array([0.05, 0.03, 0.0, -0.04, 0.0, 0.03, 0.05])
    rec = run_variant(sc, "ground_truth")
    assert rec.stopped is None
    err_t, err_r = rec.ticks["err_t"], rec.ticks["err_r"]
    assert err_t[0] > 0.02
    assert err_t[-1] < 0.003 and np.degrees(err_r[-1]) < 0.5  # the hand-eye calibration error remains
    assert np.linalg.norm(rec.ticks["qd"][-1]) < 0.01


def test_tracker_in_the_loop_run_writes_all_outputs(tmp_path):
    out = tmp_path / "run"
    cfg_file = tmp_path / "tiny.yaml"
    cfg_file.write_text(
        "duration: 2.0\nvariants: [tracker, per_frame]\ndistractors: [Ketchup]\nvideo: true\n"
        "camera: {width: 64, height: 48, fps: 10.0, external_fps: 5.0}\n"
        "occluder: {phases: [{start: 1.0, end: 1.4, cover: 1.0, slide_s: 0.1}]}\n")
    assert main(["run", str(cfg_file), "--out", str(out), "-q"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"run.h5", "summary.json", "summary.md", "errors.png", "control.png", "config.yaml",
            "video_tracker.mp4", "video_per_frame.mp4"} <= names
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"] is None
    m = s["variants"]["tracker"]
    assert m["simulated_s"] == pytest.approx(2.0)
    assert m["within_joint_limits"] and m["phases"]["occluded"]["duration_s"] > 0.3
    with h5py.File(out / "run.h5") as f:
        assert f["tracker/ticks/q"].shape == (2000, 7)
        assert f["tracker/estimates/T_co"].shape[0] > 0
        assert "tracker_stats" in f["tracker"].attrs
    assert not list(tmp_path.glob(".tmp-*"))


@pytest.mark.parametrize("setting, message", [
    ("target.label=Teapot", "target.label: unknown HOPE object"),
    ("target.standoff=1.5", "out of reach"),
    ("target.aim_offset=[0.0, 0.6, 0.0]", "outside the hand camera's view"),
    ("target.unknown_key=1", "target.unknown_key"),
    ("estimator.rate_hz=60.0", "estimator.rate_hz"),
])
def test_bad_configs_are_refused_with_one_line_and_exit_2(tmp_path, capsys, setting, message):
    out = tmp_path / "run"
    assert main(["run", "panda_tracking", "--out", str(out), "--set", setting, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists() and not list(tmp_path.glob(".tmp-*"))


def test_an_unstable_gain_stops_the_run_cleanly_and_keeps_the_data(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "panda_tracking", "--out", str(out), "-q", "--set", "duration=1.0", "--set", "video=false",
            "--set", "variants=[ground_truth]", "--set", "camera.width=64", "--set", "camera.height=48",
            "--set", "camera.fps=10.0", "--set", "controller.stiffness_r=20000.0",
            "--set", "controller.damping_ratio=0.0", "--set", "controller.rate_hz=200.0"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "stopped" in err and "limit" in err
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"] and s["variants"]["ground_truth"]["simulated_s"] < 1.0
    with h5py.File(out / "run.h5") as f:
        assert f["ground_truth/ticks/t"].shape[0] > 0


def test_bundled_config_loads_and_unknown_config_is_refused():
    assert load_run_config("panda_tracking").duration == 20.0
    with pytest.raises(ConfigError):
        load_run_config("no_such_config")
    assert ControllerConfig().rate_hz == 1000.0


def test_one_seed_fixes_the_run():
    cfg = tiny_config(0.5)
    a = run_variant(build_scenario(cfg), "per_frame")
    b = run_variant(build_scenario(cfg), "per_frame")
    for key in ("q", "tau", "T_wo_ref", "err_t"):
        np.testing.assert_array_equal(a.ticks[key], b.ticks[key])
    assert [len(e["detections"]) for e in a.estimates] == [len(e["detections"]) for e in b.estimates]


def test_track_selection_follows_the_newest_confirmed_track_when_the_followed_one_is_lost():
    from pandaloop.loop import select_track
    from tracker.types import TrackState

    def track(tid, valid, t_last, n_meas, score=0.5, obj_id=12):
        return TrackState(tid, obj_id, 16.0, np.eye(4), np.eye(6), 0.0, 0.0, valid, valid, score, t_last, n_meas,
                          np.zeros(6))

    old = track(1, False, 14.0, 40)  # unmeasured since the occlusion began: its extrapolation only
    assert select_track([old, track(2, False, 15.8, 1)], 12, 1).track_id == 1  # one estimate: maybe a flip
    assert select_track([old, track(2, False, 16.0, 2)], 12, 1).track_id == 2  # confirmed and newer
    assert select_track([old, track(2, True, 16.0, 3, 0.4), track(3, True, 16.0, 3, 0.6)], 12, 1).track_id == 3
    kept = track(1, True, 15.9, 40, 0.3)  # a valid followed track stays, even against a more confident one
    assert select_track([kept, track(2, True, 16.0, 3, 0.9)], 12, 1).track_id == 1
    assert select_track([track(5, True, 16.0, 9, obj_id=3)], 12, None) is None  # another label only


def test_a_bad_tracker_setting_is_refused_before_any_simulation(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "panda_tracking", "--out", str(out), "--set", "tracker_set=[nosuch.key=1]", "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "tracker_set[0]: nosuch.key" in err and "\n" not in err
    assert not out.exists() and not list(tmp_path.glob(".tmp-*"))
    # refused when the config is read, before any scene is built or run (not when the tracker variant starts)
    with pytest.raises(ConfigError, match=r"tracker_set\[1\]: output.tau_t"):
        load_run_config("panda_tracking", ["tracker_set=[tracks.max_unseen_s=2.5, output.tau_t=abc]"])


def test_an_output_path_that_is_a_file_is_refused_up_front_even_with_overwrite(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    assert main(["run", "panda_tracking", "--out", str(afile), "--overwrite", "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "afile" in err and "file" in err and "\n" not in err
    assert afile.read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_rate_limiter_holds_each_joint_within_the_torque_rate_of_the_last_command():
    from pandaloop.reference import limit_rate

    prev = np.zeros(7)
    ask = np.array([5.0, -5.0, 0.5, 0.0, 1.0, -0.2, 3.0])
    tau, hit = limit_rate(ask, prev, 1000.0, 1e-3)
    np.testing.assert_allclose(tau, [1.0, -1.0, 0.5, 0.0, 1.0, -0.2, 1.0])
    assert hit.tolist() == [True, True, False, False, False, False, True]
    assert limit_rate(ask, None, 1000.0, 1e-3)[0] is ask  # the first command has nothing to be limited against


def test_every_variant_keeps_the_pandas_limits_and_reports_them():
    from pandaloop.outputs import metrics

    cfg = tiny_config(1.0)
    sc = build_scenario(cfg)
    lim = cfg.panda.limits
    for variant in ("per_frame", "per_frame_limited", "tracker"):
        rec = run_variant(sc, variant)
        tau = rec.ticks["tau"]
        assert np.all(np.abs(np.diff(tau, axis=0)) <= lim.torque_rate * 1e-3 + 1e-9)
        assert np.all(np.abs(tau) <= np.asarray(lim.torque) + 1e-12)
        m = metrics(rec, sc)
        assert m["torque_rate_max"] <= lim.torque_rate + 1e-6
        assert {"rate_limited_s", "rate_limit_engagements", "would_stop"} <= set(m["limits"])
        nv = m["no_valid_reference"]
        total = nv["not_initialised_s"] + nv["occluded_or_missed_s"] + nv["rejected_s"]
        assert total == pytest.approx(m["no_valid_reference_s"], abs=1e-9)
        assert nv["not_initialised_s"] >= cfg.estimator.latency - 1e-3  # nothing before the first estimate


def test_the_tracker_reference_table_gives_what_predict_tracks_gives_at_every_tick():
    from pandaloop.loop import select_track
    from pandaloop.reference import TrackerReference
    from tracker.config import load_config
    from tracker.snapshot import predict_tracks
    from tracker.tracker import Tracker
    from tracker.types import Detection

    cfg = load_config(preset="const-velocity-recall", overrides=["output.tau_t=3e-4", "output.tau_r=0.02"])
    infos = build_scenario(tiny_config(0.2)).infos
    radius = {int(k): float(v.bounding_sphere_radius) for k, v in infos.items()}
    trk = Tracker(cfg, infos)
    rng = np.random.default_rng(3)
    T_wc = np.eye(4)
    for i in range(8):  # a box moving 5 cm/s, measured at 5 Hz, and a second, flipped track now and then
        T_co = np.eye(4)
        T_co[:3, 3] = [0.01 * i + rng.normal(0, 0.002), 0.0, 0.4]
        dets = [Detection(12, T_co, 2000, 0.9)]
        if i % 3 == 0:
            F = T_co.copy()
            F[:3, :3] = np.diag([1.0, -1.0, -1.0])
            dets.append(Detection(12, F, 2000, 0.8))
        trk.update(0.2 * i, T_wc, dets)
    snap = trk.snapshot()
    snap = snap.subset(snap.obj_id == 12)
    assert len(snap) >= 2
    dt = 1e-3
    t0 = 1.6
    table = TrackerReference(cfg, radius, dt, 120)
    table.load(snap, t0)
    followed = None
    for k in range(int(round(t0 / dt)), int(round(t0 / dt)) + 300):  # past the table's horizon: it reloads
        t = k * dt
        want = select_track(predict_tracks(snap, t, cfg, radius), 12, followed, t)
        got = table.at(t, followed)
        assert got.track_id == want.track_id and got.valid == want.valid
        np.testing.assert_allclose(got.T_wo, want.T_wo, rtol=0, atol=1e-12)
        assert got.sigma_t == pytest.approx(math.sqrt(np.trace(want.cov[3:, 3:])), rel=1e-12)
        followed = got.track_id


def test_the_jump_limiter_rejects_a_far_estimate_and_takes_the_object_when_estimates_agree():
    from pandaloop.config import JumpLimiterConfig
    from pandaloop.reference import JumpLimiter

    lim = JumpLimiter(JumpLimiterConfig(max_jump_t=0.05, grow_t=0.0, grow_deg=0.0, reinit_after=3, alpha=0.5))
    T = np.eye(4)
    assert lim.offer(0.0, T)
    near = T.copy()
    near[0, 3] = 0.02
    assert lim.offer(0.2, near) and lim.target[0, 3] == pytest.approx(0.01)  # low-passed
    far = T.copy()
    far[0, 3] = 0.3
    assert not lim.offer(0.4, far) and not lim.offer(0.6, far)
    assert lim.offer(0.8, far) and lim.target[0, 3] == pytest.approx(0.3)  # three agreeing: the object moved


def test_the_blend_reaches_the_new_reference_without_a_step():
    from pandaloop.reference import Blend

    b = Blend(0.2)
    old, new = np.eye(4), np.eye(4)
    new[0, 3] = 0.05
    b.start(1.0, old, new)
    xs = [b.apply(1.0 + k * 1e-3, new)[0, 3] for k in range(0, 201)]
    assert xs[0] == pytest.approx(0.0, abs=1e-12) and xs[-1] == pytest.approx(0.05)
    assert np.max(np.abs(np.diff(xs))) < 0.05 * 1.6 / 200  # smoothstep: at most 1.5x the mean rate


def test_distractors_that_do_not_fit_on_the_table_are_refused_not_overlapped():
    cfg = replace(tiny_config(), distractors=("Ketchup", "Popcorn", "Mustard") * 10)
    with pytest.raises(ConfigError, match="distractors: no free place on the table"):
        build_scenario(cfg)


def test_a_stale_followed_track_is_left_for_the_track_the_estimates_now_go_to():
    from pandaloop.reference import select_index

    # followed track 0 still valid (held through misses) but last measured at 10.0; track 1 measured at 11.0
    args = ([True, True], [0.9, 0.5], [30, 5], [10.0, 11.0], 0)
    assert select_index(*args, t=11.2) == 0  # by default a valid followed track is kept
    assert select_index(*args, t=10.5, stale_s=0.6) == 0  # not stale yet
    assert select_index(*args, t=11.2, stale_s=0.6) == 1  # stale, and the other one is measured
    assert select_index([True, True], [0.9, 0.5], [30, 1], [10.0, 11.0], 0, t=11.2, stale_s=0.6) == 0  # unconfirmed
    assert select_index([True, False], [0.9, 0.5], [30, 5], [10.0, 11.0], 0, t=11.2, stale_s=0.6) == 0  # not valid
