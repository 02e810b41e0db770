"""The update's fast paths give the straightforward computation's outputs to the last bit.

``Tracker.update`` updates a frame's tracks step by step across the tracks (``graph.add_many``) and, with
well-separated objects, decides the association without a cost matrix (``association.associate``). Here a small
stream (two labels, two objects of one label close enough to share the gates, a moving camera, missed
detections, an object that appears and one that leaves) runs through the tracker as it is and through the same
tracker with those two replaced by one ``add`` after another and ``assign(gated_costs(...))``: every snapshot
and every prediction must be equal byte for byte. The stream's last snapshot is also pinned to stored values
(``small_stream_outputs.json``). The remaining tests compare each stacked or fast helper with the per-item
function it replaces, on inputs that reach every branch.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

import tracker.tracker as tracker_module
from posecore.geometry import se3_exp
from tests.tracker.helpers import RADIUS, det, noisy
from tracker.association import assign, assign_tiered, associate, gated_costs
from tracker.config import load_preset
from tracker.graph import GraphError, add_many, make_graph
from tracker.motion_models import motion_model
from tracker.tracker import Tracker

FPS = 30.0


def _stream(n_frames: int = 45, seed: int = 3) -> list[tuple[float, np.ndarray, list]]:
    rng = np.random.default_rng(seed)
    starts = [(1, (-0.3, -0.1, 0.8)), (1, (-0.05, -0.1, 0.9)), (1, (0.2, -0.1, 0.7)), (1, (0.2, 0.2, 0.8)),
              (2, (0.0, 0.15, 0.75)), (2, (0.04, 0.15, 0.76))]  # the two of label 2 share their gates
    twists = [np.r_[rng.normal(0.0, 0.3, 3), rng.normal(0.0, 0.05, 3)] for _ in starts]
    frames = []
    for k in range(n_frames):
        t = k / FPS
        T_wc = se3_exp(np.r_[0.0, 0.02 * math.sin(t), 0.0, 0.01 * t, 0.0, 0.0])
        T_cw = np.linalg.inv(T_wc)
        dets = []
        for i, ((label, p), w) in enumerate(zip(starts, twists, strict=True)):
            if (i == 3 and k < 12) or (i == 2 and k > 30) or rng.random() < 0.1:  # appears, leaves, missed
                continue
            T_wo = se3_exp(np.r_[0.0, 0.0, 0.0, p]) @ se3_exp(w * t)
            dets.append(det(label, noisy(T_cw @ T_wo, 40000.0, rng)))
        frames.append((t, T_wc, dets))
    return frames


def _digest(cfg, frames) -> str:
    tr = Tracker(cfg, RADIUS)
    h = hashlib.sha256()
    for t, T_wc, dets in frames:
        tr.update(t, T_wc, dets)
        b = tr.snapshot()
        for a in (b.track_id, b.obj_id, b.t, b.T_wo, b.cov, b.n_meas, b.score, b.has_score):
            h.update(np.ascontiguousarray(a).tobytes())
        for name in sorted(b.motion):
            h.update(np.ascontiguousarray(b.motion[name]).tobytes())
        for s in tr.predict(t + 0.01):
            h.update(s.T_wo.tobytes() + s.cov.tobytes() + s.twist.tobytes())
            h.update(repr((s.track_id, s.vol_t, s.vol_r, s.confident, s.valid, s.score, s.n_meas)).encode())
    assert tr.stats["tracks_created"] >= 6
    return h.hexdigest()


def _one_after_another(graphs, t, T_wo, covs):
    out = []
    for g, T, c in zip(graphs, T_wo, covs, strict=True):
        try:
            out.append(g.add(t, T, c))
        except GraphError as exc:
            out.append(exc)
    return out


def _full_association(T_pred, T_meas, info, gate_t, gate_r, method="hungarian", first=None):
    cost = gated_costs(T_pred, T_meas, info, gate_t, gate_r)
    return assign(cost, method) if first is None else assign_tiered(cost, first, method)


def _configs():
    cv = load_preset("const-velocity-recall")
    ca = dataclasses.replace(cv, motion=dataclasses.replace(cv.motion, model="constant_acceleration"))
    tiered = dataclasses.replace(cv, association=dataclasses.replace(cv.association, established_min_meas=5))
    return {"const-velocity": cv, "const-pose": load_preset("const-pose-recall"), "const-acceleration": ca,
            "tiered": tiered, "short-horizon": load_preset("short-horizon")}


@pytest.mark.parametrize("name", list(_configs()))
def test_update_equals_the_straightforward_computation(name, monkeypatch):
    cfg = _configs()[name]
    frames = _stream(30 if name == "const-acceleration" else 45)
    fast = _digest(cfg, frames)
    calls = {"gated_costs": 0}

    def counted(*args):
        calls["gated_costs"] += 1
        return _full_association(*args)

    monkeypatch.setattr(tracker_module, "add_many", _one_after_another)
    monkeypatch.setattr(tracker_module, "associate", counted)
    assert _digest(cfg, frames) == fast
    assert calls["gated_costs"] > 0


def test_the_stream_takes_both_association_paths(monkeypatch):
    import tracker.association as association

    full = {"n": 0}
    real = association.gated_costs

    def counted(*args):
        full["n"] += 1
        return real(*args)

    monkeypatch.setattr(association, "gated_costs", counted)
    tr = Tracker(load_preset("const-velocity-recall"), RADIUS)
    frames = _stream()
    for t, T_wc, dets in frames:
        tr.update(t, T_wc, dets)
    # label 2's pair always shares its gates (full computation); label 1 is decided without costs
    assert 0 < full["n"] < 2 * len(frames) - 5


def _graphs(cfg) -> list:
    out = []
    for i in range(4):
        g = make_graph(cfg, 0.0, se3_exp(np.r_[0.0, 0.0, 0.0, 0.1 * i, 0.0, 0.7]), np.eye(6) * 1e-4, phase=i)
        for k in range(1, 13):
            g.add(k / FPS, se3_exp(np.r_[0.0, 0.0, 0.01 * k, 0.1 * i, 0.0, 0.7]), np.eye(6) * 1e-4)
        out.append(g)
    return out


def _same(a, b) -> bool:
    return (a.t == b.t and a.T_wo.tobytes() == b.T_wo.tobytes() and a.cov.tobytes() == b.cov.tobytes()
            and {k: v.tobytes() for k, v in a.motion.items()} == {k: v.tobytes() for k, v in b.motion.items()})


@pytest.mark.parametrize("name", list(_configs()))
def test_add_many_equals_add_one_after_another_with_failing_graphs(name):
    cfg = _configs()[name]
    rng = np.random.default_rng(8)
    T_wo = [se3_exp(np.r_[rng.normal(0, 0.01, 3), 0.1 * i, 0.0, 0.7]) for i in range(4)]
    covs = [np.eye(6) * 1e-4, np.full((6, 6), np.nan), np.eye(6) * 2e-4, np.zeros((6, 6))]  # two cannot work
    a, b = _graphs(cfg), _graphs(cfg)
    got = add_many(a, 13 / FPS, T_wo, covs)
    want = _one_after_another(b, 13 / FPS, T_wo, covs)
    assert [isinstance(g, GraphError) for g in got] == [isinstance(w, GraphError) for w in want]
    assert isinstance(got[1], GraphError)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        if not isinstance(g, GraphError):
            assert _same(g, w)  # and the update after that is the same too
            assert _same(a[i].add(14 / FPS, T_wo[i], covs[0]), b[i].add(14 / FPS, T_wo[i], covs[0]))


def test_associate_equals_assign_of_gated_costs():
    rng = np.random.default_rng(11)
    fast = 0
    for _ in range(1500):
        n, m = int(rng.integers(0, 8)), int(rng.integers(0, 8))
        spread = 10.0 ** rng.uniform(-1.5, 0.5)
        T_pred = np.array([se3_exp(np.r_[rng.normal(size=3) * 2, rng.normal(size=3) * spread])
                           for _ in range(n)]).reshape(n, 4, 4)
        T_meas = np.array([T_pred[rng.integers(n)] @ se3_exp(np.r_[rng.normal(size=3) * 10.0 ** rng.uniform(-3, 0.3),
                                                                   rng.normal(size=3) * 10.0 ** rng.uniform(-3, -0.7)])
                           if n and rng.random() < 0.85 else se3_exp(rng.normal(size=6)) for _ in range(m)])
        T_meas = T_meas.reshape(m, 4, 4)
        info = np.linalg.inv(np.array([np.diag(10.0 ** rng.uniform(-7, -1, 6)) for _ in range(m)]).reshape(m, 6, 6))
        gate_t = float(rng.choice([0.05, 0.1, 0.3]))
        gate_r = math.radians(float(rng.choice([10.0, 30.0, 180.0])))
        if n and m and rng.random() < 0.1:  # a pair exactly at the rotation gate
            gate_r = float(np.linalg.norm(se3_log_rot(T_pred[0], T_meas[0])))
        first = rng.random(n) < 0.5 if rng.random() < 0.5 else None
        for method in ("hungarian", "greedy"):
            want = _full_association(T_pred, T_meas, info, gate_t, gate_r, method, first)
            assert associate(T_pred, T_meas, info, gate_t, gate_r, method, first) == want
            fast += method == "hungarian" and bool(want)
    assert fast > 100


def se3_log_rot(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    from posecore.geometry import so3_log_batch

    return so3_log_batch((T_a[:3, :3].T @ T_b[:3, :3])[None])[0]


def test_assign_reads_off_unambiguous_pairs_as_linear_sum_assignment_would():
    from scipy.optimize import linear_sum_assignment

    rng = np.random.default_rng(0)
    for _ in range(3000):
        m, n = int(rng.integers(1, 8)), int(rng.integers(1, 8))
        cost = rng.exponential(size=(m, n)) * 10.0 ** rng.uniform(-3, 3)
        cost[rng.random((m, n)) < rng.uniform(0.3, 1.0)] = np.inf
        finite = np.isfinite(cost)
        if not finite.any():
            continue
        rows, cols = linear_sum_assignment(np.where(finite, cost, 1e6 * (cost[finite].max() + 1.0)))
        want = [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if finite[i, j]]
        assert assign(cost) == want


@pytest.mark.parametrize("model", ["constant_pose", "constant_velocity", "constant_acceleration"])
def test_stacked_predictions_equal_extrapolate_pose(model):
    cfg = load_preset("const-velocity-recall")
    m = motion_model(dataclasses.replace(cfg.motion, model=model))
    rng = np.random.default_rng(1)
    n = 12
    T = np.array([se3_exp(rng.normal(size=6)) for _ in range(n)])
    derivs = [rng.normal(size=(n, 6)) for _ in m.derivatives]
    dt = rng.uniform(0.0, 0.1, n)
    dt[3], dt[5] = 0.0, -0.01
    one = [m.extrapolate_pose(T[i], {d: derivs[j][i] for j, d in enumerate(m.derivatives)}, float(dt[i]))
           for i in range(n)]
    assert np.asarray(m.extrapolate_poses(T, derivs, dt)).tobytes() == np.array(one).tobytes()


@pytest.mark.parametrize("preset", ["const-velocity-recall", "const-pose-recall"])
def test_small_stream_outputs_are_pinned(preset):
    # small_stream_outputs.json: the last snapshot of _stream() (ids, measurement counts, positions, covariance
    # diagonals to 12 digits, validity), written by the tracker before the fast paths; a tolerance instead of
    # bytes, so that another CPU's last bits do not fail it
    want = json.loads(Path(__file__).with_name("small_stream_outputs.json").read_text())[preset]
    tr = Tracker(load_preset(preset), RADIUS)
    for t, T_wc, dets in _stream():
        tr.update(t, T_wc, dets)
    b = tr.snapshot()
    assert b.track_id.tolist() == want["track_id"] and b.n_meas.tolist() == want["n_meas"]
    np.testing.assert_allclose(b.T_wo[:, :3, 3], want["t"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.diagonal(b.cov, axis1=1, axis2=2), want["cov_diag"], rtol=1e-9)
    assert [s.valid for s in tr.predict(44 / FPS)] == want["valid"]
