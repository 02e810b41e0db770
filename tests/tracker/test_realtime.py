"""RealtimeTracker: the factor graphs in a worker process, predict from shared-memory snapshots."""

import dataclasses
import multiprocessing as mp
import os
import subprocess
import sys
import textwrap
import threading
import time
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest

from posecore.geometry import se3_exp, se3_exp_batch
from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import MotionConfig, TrackerConfig, load_preset
from tracker.motion_models import MOTION_MODELS
from tracker.realtime import _HAS_SCORE, RealtimeTracker, WorkerDied, _Layout, record_dtype
from tracker.snapshot import SnapshotBatch, predict_tracks
from tracker.tracker import Tracker

FPS = 30.0
ROOT = Path(__file__).resolve().parents[2]


def stream(n=40, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        T1 = pose((-0.1, 0.0, 0.6)) @ se3_exp(np.r_[0, 0, 0.3, 0.15, 0, 0] * k / FPS)
        T2 = pose((0.2, 0.0, 0.7), (0.0, 0.4, 0.0))
        dets = [det(1, noisy(T1, 40000.0, rng)), det(2, noisy(T2, 20000.0, rng), score=0.7)]
        if k % 7 == 3:
            dets.append(det(1, noisy(T1 @ se3_exp(np.r_[0, 0, 3.14, 0, 0, 0]), 40000.0, rng)))  # flipped hypothesis
        if k % 11 == 5:
            dets = dets[:1]
        out.append((k / FPS, np.eye(4), dets))
    return out


def same(a, b):
    assert len(a) == len(b) > 0
    for x, y in zip(a, b, strict=True):
        assert (x.track_id, x.obj_id, x.n_meas, x.t_last, x.confident, x.valid) == \
            (y.track_id, y.obj_id, y.n_meas, y.t_last, y.confident, y.valid)
        assert np.array_equal(x.T_wo, y.T_wo) and np.array_equal(x.cov, y.cov)
        assert np.array_equal(x.twist, y.twist)
        assert (x.vol_t, x.vol_r, x.score) == (y.vol_t, y.vol_r, y.score)


@pytest.mark.parametrize("preset", ["const-velocity-recall", "const-pose-recall", "passthrough",
                                    "const-velocity-recall:constant_acceleration", "const-pose-recall:sight"])
def test_same_predictions_as_tracker(preset):
    preset, _, model = preset.partition(":")
    cfg = load_preset(preset)
    if model == "sight":  # the camera centre the line-of-sight rule needs travels too
        cfg = dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, suppress_line_of_sight=0.5))
    elif model:  # the model's own snapshot fields travel through shared memory
        cfg = dataclasses.replace(cfg, motion=dataclasses.replace(cfg.motion, model=model))
    tr = Tracker(cfg, RADIUS)
    frames = stream()
    with RealtimeTracker(cfg, RADIUS, max_pending=1000) as rt:
        for i, f in enumerate(frames):
            tr.update(*f)
            assert rt.update(*f, wait=(i == 10))
            if i == 10:  # caught up mid-stream
                same(tr.predict(f[0] + 0.02), rt.predict(f[0] + 0.02))
        rt.sync()
        t_end = frames[-1][0]
        for t in (t_end - 0.5, t_end, t_end + 0.01, t_end + 0.5):
            same(tr.predict(t), rt.predict(t))
        assert np.array_equal(rt.snapshot().viewpoint, tr.snapshot().viewpoint)  # the last frame's camera centre
        assert rt.stats["frames"] == tr.stats["frames"] == len(frames)
        assert rt.stats["tracks_created"] == tr.stats["tracks_created"]
        assert rt.pending == 0 and rt.processed == len(frames)
        lat = rt.update_latencies()
        assert lat.shape == (len(frames), 3) and (lat[:, 0] > 0).all() and (lat[:, 1] >= lat[:, 0]).all()
        assert rt.update_latencies().shape == (0, 3)


def test_a_label_subset_of_the_snapshot_predicts_the_same_tracks():
    # the flipped hypotheses make a second track of label 1 (same-label suppression must come out the same)
    cfg = load_preset("const-velocity-recall")
    tr = Tracker(cfg, RADIUS)
    for f in stream():
        tr.update(*f)
    snap = tr.snapshot()
    sub = snap.subset(snap.obj_id == 1)
    assert 0 < len(sub) < len(snap)
    t = stream()[-1][0] + 0.05
    same([s for s in predict_tracks(snap, t, cfg, RADIUS) if s.obj_id == 1], predict_tracks(sub, t, cfg, RADIUS))


def test_predict_keeps_answering_while_a_long_update_runs():
    """Structural, no clock: predict calls from another thread complete while the worker is inside one long
    update (no frame finished between the call's start and end), and each returns a snapshot at least as new
    as the last one published when it was called."""
    rng = np.random.default_rng(5)
    truths = [pose((rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), rng.uniform(0.5, 1.5)), tuple(rng.normal(size=3)))
              for _ in range(100)]

    def frame(k):  # 100 objects: 100 GTSAM smoothers to create or update, a long update on purpose
        return k / FPS, np.eye(4), [det(i + 1, noisy(T, 40000.0, rng)) for i, T in enumerate(truths)]

    n_frames = 5
    frames = [frame(k) for k in range(n_frames)]
    calls = []  # (frames processed at the start, frames pending at the start, processed at the end, newest t)
    stop = threading.Event()
    with RealtimeTracker(load_preset("const-pose-recall"), None, max_pending=1000) as rt:
        rt.update(*frames[0], wait=True)

        def loop():
            while not stop.is_set():
                p0, pending = rt.processed, rt.pending
                states = rt.predict(1.0)
                calls.append((p0, pending, rt.processed, max(s.t_last for s in states)))

        th = threading.Thread(target=loop)
        th.start()
        try:
            for f in frames[1:]:
                rt.update(*f)
            rt.sync()
        finally:
            stop.set()
            th.join()
        newest = max(s.t_last for s in rt.predict(1.0))
    t_of = [f[0] for f in frames]
    during = [c for c in calls if c[1] > 0 and c[0] == c[2]]  # answered while frame c[0] was being processed
    assert len(during) >= 20 and len({c[0] for c in during}) >= 2, (len(calls), len(during))
    assert all(t_last >= t_of[p0 - 1] for p0, _, _, t_last in calls)  # never older than what was published
    assert [c[3] for c in calls] == sorted(c[3] for c in calls)  # and never going back
    assert newest == t_of[-1]  # after sync: the last frame's snapshot


@pytest.mark.perf
def test_predict_latency_while_the_worker_is_busy():
    """Absolute latencies: machine-dependent, run with -m perf on an idle machine (benchmarks carry the
    numbers)."""
    cfg = load_preset("const-velocity-recall")
    frames = stream(200)
    with RealtimeTracker(cfg, RADIUS, max_pending=1000) as rt:
        for f in frames[:5]:
            rt.update(*f)
        rt.sync()
        for f in frames[5:]:  # a backlog of ~0.2-0.5 s of GTSAM work in the worker
            rt.update(*f)
        lat, seen_gens = [], set()
        while rt.pending > 20:
            a = time.perf_counter()
            states = rt.predict(frames[-1][0])
            lat.append(time.perf_counter() - a)
            seen_gens.add(rt._cache[0])
            assert states
        rt.sync()
    lat = np.array(lat)
    assert len(lat) > 100 and len(seen_gens) > 10  # predict ran while the worker kept publishing
    assert np.median(lat) < 1e-3 and np.percentile(lat, 99) < 5e-3, (np.median(lat), lat.max())
    assert lat.max() < 20e-3


def test_drops_frames_when_the_worker_is_behind():
    with RealtimeTracker(load_preset("const-velocity-recall"), RADIUS, max_pending=2) as rt:
        sent = [rt.update(*f) for f in stream(30)]
        rt.sync()
        dropped = rt.stats["dropped_updates_worker_behind"]
        assert dropped == sent.count(False) and dropped > 0
        assert rt.stats["frames"] == sent.count(True) == rt.processed


def test_bad_input_is_counted_not_fatal():
    with RealtimeTracker(load_preset("const-pose-recall"), RADIUS) as rt:
        assert rt.update(0.0, np.eye(4), [det(1, pose())])
        assert rt.update(float("nan"), np.eye(4), [])
        assert not rt.update(0.1, np.eye(4), [lambda: 0])  # unpicklable
        assert rt.update(0.2, np.full((4, 4), np.nan), [det(1, pose())])
        assert rt.update(0.3, np.eye(4), [det(99, pose()), det(1, np.full((4, 4), np.inf))], wait=True)
        s = rt.stats
        assert s["rejected_frame_bad_time"] == 1 and s["rejected_frame_unpicklable"] == 1
        assert s["rejected_frame_bad_camera"] == 1 and s["rejected_detection_unknown_id"] == 1
        assert s["rejected_detection_bad_pose"] == 1 and rt.n_tracks == 1 and rt.alive


def test_worker_crash_and_close():
    with RealtimeTracker(load_preset("const-velocity-recall"), RADIUS) as rt:
        frames = stream(10)
        for f in frames:
            rt.update(*f)
        rt.sync()
        before = rt.predict(1.0)
        rt._proc.kill()
        rt._proc.join(5)
        assert not rt.alive
        with pytest.raises(WorkerDied):
            rt.update(1.0, np.eye(4), [])
        with pytest.raises(WorkerDied):
            rt.sync()
        same(before, rt.predict(1.0))  # the last snapshot is still served
        name = rt._shm.name
    assert not Path("/dev/shm", name.lstrip("/")).exists() or sys.platform != "linux"
    rt.close()  # idempotent
    same(before, rt.predict(1.0))
    with pytest.raises(WorkerDied):
        rt.update(2.0, np.eye(4), [])


def test_worker_exits_when_the_parent_dies():
    code = textwrap.dedent("""
        import os, sys
        from tracker.config import load_preset
        from tracker.realtime import RealtimeTracker
        if __name__ == "__main__":
            rt = RealtimeTracker(load_preset("const-pose-recall"), {1: 0.05})
            print(rt.worker_pid, flush=True)
            os._exit(0)  # no cleanup at all
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    pid = int(r.stdout.split()[0])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _running(pid):
        time.sleep(0.05)
    assert not _running(pid)


def _running(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return "\nState:\tZ" not in status


def test_batched_motion_matches_the_per_track_functions():
    rng = np.random.default_rng(4)
    cfg = load_preset("const-velocity-recall").motion
    xi = np.vstack([rng.normal(size=(5, 6)), np.zeros((1, 6)), np.r_[1e-10, 0, 0, 0.1, 0, 0]])
    E = se3_exp_batch(xi)
    for i in range(len(xi)):
        assert np.allclose(E[i], se3_exp(xi[i]), atol=1e-13)
    n = len(xi)
    T = np.stack([se3_exp(rng.normal(size=6)) for _ in range(n)])
    A = rng.normal(size=(n, 6, 6)) * 0.01
    cov = A @ A.transpose(0, 2, 1) + np.eye(6) * 1e-6
    motion = {"twist": xi, "cov_twist": cov * 3.0, "twist_rate": xi[::-1] * 0.5, "cov_twist_rate": cov * 7.0}
    dt = np.array([0.1, 0.0, 0.3, 1.0, 0.0, 0.05, 0.2])
    for cls in MOTION_MODELS.values():
        model = cls(cfg)
        P, C, tw = model.extrapolate_batch(T, cov, motion, dt)
        for i in range(n):
            row = {k: v[i] for k, v in motion.items()}
            assert np.allclose(P[i], model.extrapolate_pose(T[i], row, dt[i]), atol=1e-12), cls.name
            assert np.allclose(C[i], model.extrapolate_cov(cov[i], row, dt[i]), rtol=1e-12, atol=1e-18), cls.name
            want_tw = model.extrapolate_derivatives(model.derivatives_of(row), dt[i])[:1]
            assert np.allclose(tw[i], want_tw[0] if want_tw else np.zeros(6), atol=1e-14), cls.name
        if cls.name == "constant_velocity":  # the closed form, by hand
            for i in range(n):
                assert np.allclose(P[i], T[i] @ se3_exp(xi[i] * dt[i]), atol=1e-12)
    assert len(SnapshotBatch.of(()).snapshots()) == 0


def test_replay_cli_both_modes(tmp_path, capsys):
    from tests.tracker.test_offline import make_dataset
    from tracker.cli import main

    lay, _, _ = make_dataset(tmp_path / "ds", n_frames=10)
    for extra in ([], ["--in-process"]):
        assert main(["replay", str(lay.root), "--detections", str(tmp_path / "ds"), "--preset",
                     "const-velocity-recall", "--speed", "4", *extra]) == 0
        out = capsys.readouterr().out
        assert "predict" in out and "update" in out
        assert ("publish" in out) == (not extra) and ("in-process" in out) == bool(extra)


TORN_CAPACITY = 400  # records of 824 bytes: a copy long enough for the writer to lap it now and then


def _torn_dtype() -> np.dtype:
    """The records of the constant-velocity model (pose, covariance, twist and its covariance)."""
    return record_dtype(dataclasses.replace(TrackerConfig(), motion=MotionConfig(model="constant_velocity")))


def _torn_n(g: int) -> int:
    """Records in generation g: odd ones (buffer 1) tiny, so that the writer is soon back on buffer 0 with the
    next even one while a reader may still be copying the previous even one (large): laps are frequent."""
    return 1 if g % 2 else TORN_CAPACITY - g % 7


def _generation(g: int) -> SnapshotBatch:
    """Generation g: ``_torn_n(g)`` records, every field of every record derived from g only."""
    n = _torn_n(g)
    full = np.full
    motion = {"twist": full((n, 6), -float(g)), "cov_twist": full((n, 6, 6), g + 0.75)}
    return SnapshotBatch(full(n, g, np.int64), full(n, g + 1, np.int64), full(n, float(g)), full((n, 4, 4), g + 0.5),
                         full((n, 6, 6), g + 0.25), motion, full(n, g + 0.125), full(n, g % 3 == 0),
                         full(n, 2 * g, np.int64))


def _publish_generations(shm_name: str, lock, n_gen: int) -> None:  # the writer process (spawn: importable)
    shm = shared_memory.SharedMemory(name=shm_name)
    lay = _Layout(shm.buf, TORN_CAPACITY, _torn_dtype(), lock)
    for g in range(1, n_gen + 1):
        lay.publish(_generation(g))
    del lay
    shm.close()


def _check_untorn(g: int, recs: np.ndarray) -> None:
    assert len(recs) == _torn_n(g), (g, len(recs))
    flags = (g % 3 == 0) * _HAS_SCORE
    for name, want in (("track_id", g), ("obj_id", g + 1), ("n_meas", 2 * g), ("flags", flags), ("t", g),
                       ("score", g + 0.125), ("T_wo", g + 0.5), ("cov", g + 0.25), ("twist", -g),
                       ("cov_twist", g + 0.75)):
        assert (recs[name] == want).all(), (g, name)


def test_concurrent_readers_never_see_a_torn_snapshot():
    """A writer process publishes generations as fast as it can while reader threads copy them: every accepted
    copy is one whole generation (each field of each record and the record count
    derived from the same g), and each reader's generations never go back."""
    ctx = mp.get_context("spawn")
    lock = ctx.Lock()
    n_gen = 6000
    shm = shared_memory.SharedMemory(create=True, size=_Layout.size(TORN_CAPACITY, _torn_dtype()))
    try:
        lay = _Layout(shm.buf, TORN_CAPACITY, _torn_dtype(), lock)
        lay.ctrl[:] = 0
        for h in lay.hdr:
            h[:] = 0
        writer = ctx.Process(target=_publish_generations, args=(shm.name, lock, n_gen))
        seen: list[list[int]] = [[] for _ in range(3)]
        errors: list[BaseException] = []

        def reader(lay: _Layout, out: list[int]) -> None:
            try:
                while writer.is_alive() or not out or out[-1] < n_gen:
                    got = lay.read()
                    if got is not None and got[0] > (out[-1] if out else 0):  # 0: nothing published yet
                        _check_untorn(*got)
                        out.append(got[0])
            except BaseException as exc:  # noqa: BLE001 - re-raised in the test's thread
                errors.append(exc)

        threads = [threading.Thread(target=reader, args=(lay, out)) for out in seen]
        writer.start()
        for th in threads:
            th.start()
        writer.join(120)
        for th in threads:
            th.join(30)
        assert writer.exitcode == 0 and not any(th.is_alive() for th in threads)
        if errors:
            raise errors[0]
        for out in seen:
            assert out == sorted(out) and out[-1] == n_gen and len(out) >= 10, (len(out), out[-3:])
        lay = threads = None  # drop the views before unmapping
    finally:
        shm.close()
        shm.unlink()
