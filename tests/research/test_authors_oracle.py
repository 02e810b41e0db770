"""The oracle harness: the authors' output rule re-applied to stored outputs, the project's stored runs with
measurement counts, front read-outs, the true-camera input, the refusal without --authors-src; and (only where
the authors' snapshot is present) their tracker run by the driver, its own validity flags reproduced."""

from pathlib import Path

import numpy as np
import pytest

from posecore.errors import UserError
from research.authors_oracle import main
from research.authors_tracker import AuthorsOutputs, authors_valid, load_authors
from research.fronts import ProjectOutputs, front_gap, front_summary, precision_at_recall, recall_at_precision
from research.operating_point import OperatingPoint
from research.oracle_compare import true_camera_detections
from research.protocol import with_output
from research.sweep import TrackOutputs
from tests.research.test_experiments import _tiny
from tracker.config import load_preset

AUTHORS_SRC = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "authors-temporal-pose"


def test_authors_rule_thresholds_then_overlaps_in_their_order():
    obj = np.array([1, 1, 1, 2])
    pos = np.array([[0, 0, 0], [0.01, 0, 0], [1, 0, 0], [0.01, 0, 0]], dtype=float)
    vt = np.array([1e-6, 1e-6, 1e-6, 1e-6])
    vr = np.array([1e-4, 1e-4, 1e-2, 1e-4])
    det = np.array([2.0, 1.0, 1.0, 5.0])
    # 0 and 1 overlap (same label, 1 cm): the smaller determinant (1) wins; 2 fails tau_r; 3 is another label
    assert authors_valid(obj, pos, vt, vr, det, 1e-5, 1e-3, 0.05).tolist() == [False, True, False, True]
    # a larger earlier determinant loses to a later one; with no radius both stay
    assert authors_valid(obj, pos, vt, vr, det[[1, 0, 2, 3]], 1e-5, 1e-3, 0.05).tolist() == [True, False, False, True]
    assert authors_valid(obj, pos, vt, vr, det, 1e-5, 1e-3, 0.0).tolist() == [True, True, False, True]


def test_authors_outputs_round_trip_and_confirmation(tmp_path):
    T = np.repeat(np.eye(4)[None], 2, axis=0)
    frames = {(3, 1): (T, np.array([5, 6]), np.array([1, 2]), np.zeros((2, 3)), np.array([1e-6, 1e-6]),
                       np.array([1e-4, 1e-4]), np.array([1.0, 1.0]), np.array([True, True]), np.array([1, 7])),
              (3, 2): (np.zeros((0, 4, 4)), np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0),
                       np.zeros(0), np.zeros(0), np.zeros(0, bool), np.zeros(0, int))}
    out = AuthorsOutputs(frames, 0.05)
    out.save(tmp_path / "a.npz")
    back = AuthorsOutputs.load(tmp_path / "a.npz")
    assert sorted(back.frames) == [(3, 1), (3, 2)] and back.reject_overlaps == 0.05
    assert [e.obj_id for e in back.estimates(1e-5, 1e-3)] == [5, 6]
    assert [e.obj_id for e in back.estimates(1e-5, 1e-3, min_meas=5)] == [6]  # the track with 7 measurements
    assert back.estimates(1e-7, 1e-3) == [] and back.subset([4]).frames == {}


def test_front_read_outs():
    pts = [OperatingPoint(1, 1, 0.40, 0.80), OperatingPoint(2, 2, 0.50, 0.70), OperatingPoint(3, 3, 0.60, 0.65),
           OperatingPoint(4, 4, 0.45, 0.60)]
    assert precision_at_recall(pts, 0.45) == 0.70 and precision_at_recall(pts, 0.7) is None
    assert recall_at_precision(pts, 0.66) == 0.50
    s = front_summary(pts, (0.45, 0.66))
    assert [f[0] for f in s["front"]] == [0.40, 0.50, 0.60]  # the dominated point is not on the front
    assert s["precision_gain"] == pytest.approx(0.04) and s["recall_gain"] == pytest.approx(0.05)
    assert front_gap(pts, pts[:1], [0.4, 0.5]) == [(0.4, 0.8, 0.8), (0.5, 0.70, None)]


def test_project_outputs_give_the_trackers_rule_and_a_confirmation_count(tmp_path):
    from posebop.models import read_models_info
    from tracker.offline import run_dataset

    root, (csv,) = _tiny(tmp_path)
    radius = {i: m.bounding_sphere_radius for i, m in read_models_info(root / "models/models_info.json").items()}
    cfg = with_output(load_preset("authors-const-pose-recall"), 1e-3, 1e-1)
    run_dataset(root, csv, cfg, tmp_path / "loose_Exp-test.csv")
    ours = ProjectOutputs.from_h5(tmp_path / "loose_Exp-test.h5")
    theirs = TrackOutputs.from_h5(tmp_path / "loose_Exp-test.h5")
    for tt, tr in ((1e-3, 1e-1), (3e-6, 2e-3)):
        a, b = ours.estimates(tt, tr, radius), theirs.estimates(tt, tr, radius)
        assert [(e.scene_id, e.im_id, e.obj_id, e.score) for e in a] == [
            (e.scene_id, e.im_id, e.obj_id, e.score) for e in b]
    for sight in (0.5, 20.0):  # the line-of-sight rule too, the same outputs by both re-thresholdings
        a, b = ours.estimates(1e-3, 1e-1, radius, sight_scale=sight), theirs.estimates(1e-3, 1e-1, radius,
                                                                                        sight_scale=sight)
        assert [(e.scene_id, e.im_id, e.obj_id, e.score) for e in a] == [
            (e.scene_id, e.im_id, e.obj_id, e.score) for e in b]
    every = ours.estimates(1e-3, 1e-1, radius)
    confirmed = ours.estimates(1e-3, 1e-1, radius, min_meas=4)
    assert 0 < len(confirmed) < len(every)
    # a track counts its measurements from its first frame on: none has 4 before the dataset's 4th image
    assert min(e.im_id for e in confirmed) >= min(e.im_id for e in every) + 3


def test_true_camera_input_replaces_only_the_camera_poses(tmp_path):
    from posebop.formats.sidecar import read_sidecar, sidecar_path
    from posebop.scene import read_scene_camera
    from posecore.geometry import invert

    root, (csv,) = _tiny(tmp_path)
    out = true_camera_detections(root, csv, tmp_path / "tc")
    assert out.name.startswith("truecam_") and out.read_bytes() == csv.read_bytes()
    a, b = read_sidecar(sidecar_path(csv)), read_sidecar(sidecar_path(out))
    assert np.array_equal(a.n_px, b.n_px) and sorted(a.frames) == sorted(b.frames)
    for sid, fr in b.frames.items():
        cams = read_scene_camera(root / "test" / f"{sid:06d}" / "scene_camera.json")
        assert np.allclose(fr.T_wc, [invert(cams[int(i)].T_cw) for i in fr.im_id])
        assert np.array_equal(fr.t, a.frames[sid].t)


def test_refuses_without_authors_src(tmp_path, capsys):
    with pytest.raises(UserError, match="--authors-src"):
        load_authors(None)
    with pytest.raises(UserError, match="--authors-src"):
        load_authors(tmp_path)
    root, (csv,) = _tiny(tmp_path)
    assert main(["--static", str(root), "--measurements", str(csv.parent), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--authors-src" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not (AUTHORS_SRC / "sam" / "SamWrapper.py").is_file(), reason="the authors' snapshot is absent")
def test_their_tracker_runs_and_its_validity_is_reproduced(tmp_path):
    from research.authors_tracker import AUTHORS_PARAMS, run_authors

    root, (csv,) = _tiny(tmp_path)
    mods = load_authors(AUTHORS_SRC)
    for model in ("const-pose", "const-velocity"):
        out = run_authors(mods, root, csv, [0, 1], model, "true", log=lambda *_: None)
        p = AUTHORS_PARAMS[model]
        assert sorted({k[0] for k in out.frames}) == [0, 1] and len(out.frames) == 16
        n_valid = 0
        for T_co, obj, _, pos, vt, vr, det, valid, n in out.frames.values():
            again = authors_valid(obj, pos, vt, vr, det, p["t_validity_treshold"], p["R_validity_treshold"],
                                  p["reject_overlaps"])
            assert np.array_equal(again, valid)  # their own flags at their thresholds
            assert (n >= 1).all() and T_co.shape == (len(obj), 4, 4)
            n_valid += int(valid.sum())
        assert len(out.estimates(p["t_validity_treshold"], p["R_validity_treshold"])) == n_valid


def test_best_candidate_is_chosen_on_the_ablation_by_the_precision_rule():
    from research.oracle_ablation import best_candidate
    from research.oracle_compare import ablation_rows

    rows = [{"tracker": "authors", "label": "a", "precision_at_per_frame_recall": 0.9,
             "recall_at_per_frame_precision": 0.6, "front": []},
            {"tracker": "project", "label": "p", "precision_at_per_frame_recall": 0.70,
             "recall_at_per_frame_precision": 0.5, "front": []},
            {"tracker": "project", "label": "q", "output": {"min_meas": 5}, "precision_at_per_frame_recall": 0.72,
             "recall_at_per_frame_precision": 0.4, "front": []},
            {"tracker": "project", "label": "true", "camera": "true", "precision_at_per_frame_recall": 0.8,
             "recall_at_per_frame_precision": 0.6, "front": []},
            {"tracker": "project", "label": "none", "precision_at_per_frame_recall": None,
             "recall_at_per_frame_precision": None, "front": []}]
    # the authors' rows and the true-camera input are never the project's candidate
    assert best_candidate({"rows": rows}) == {"tracker": "project", "label": "q", "output": {"min_meas": 5}}
    assert best_candidate({"rows": rows[:1]}) is None
    for model in ("const-pose", "const-velocity"):
        got = ablation_rows(model)
        assert got[0]["tracker"] == "authors" and all("preset" in r for r in got if r["tracker"] == "project")


def test_front_diagnostics_count_every_track_birth_and_split_the_false_share(tmp_path):
    from posebop.formats.tracks import iter_scenes
    from research.front_diagnostics import births, credit
    from tracker.offline import run_dataset

    root, (csv,) = _tiny(tmp_path)
    run_dataset(root, csv, load_preset("const-velocity-recall"), tmp_path / "cv_Exp-test.csv")
    kinds, angles = births(tmp_path / "cv_Exp-test.h5")
    n_tracks = sum(len(s.tracks) for s in iter_scenes(tmp_path / "cv_Exp-test.h5"))
    assert sum(kinds.values()) == n_tracks > 0 and all(a > 10.0 for a in angles)
    (row,) = credit(root, [0, 1], [csv])
    for m in ("mssd", "mspd"):
        v = row[m]
        # the false share of the metric is the wrong outputs plus the partial credit of the matched ones
        assert v["wrong"] + v["partial"] == pytest.approx(1.0 - v["matched"] * v["credit"])


def test_precision_ceiling_caps_an_image_objects_credit_at_its_instances():
    from research.front_diagnostics import precision_ceiling

    bounds = [((0, 1, 5), 1, 0.8), ((0, 1, 5), 1, 0.7), ((0, 2, 5), 1, 0.5), ((0, 2, 6), 0, 0.0)]
    got = precision_ceiling(bounds, 4, [0.2, 0.3, 0.4])
    # gains 0.8, 0.5, then the second output of (0, 1, 5) adds only 0.2 (one instance), the one without GT 0
    assert got["outputs"] == 4 and got["max_recall"] == pytest.approx(1.5 / 4)
    assert got["points"][0.2] == {"outputs": 1, "precision": pytest.approx(0.8)}
    assert got["points"][0.3] == {"outputs": 2, "precision": pytest.approx(0.65)}
    assert got["points"][0.4] is None


def test_no_output_rule_lies_above_the_ceiling_of_its_run_and_the_truth_reaches_one(tmp_path):
    from posebop.results import Estimate, write_results
    from posebop.scene import read_scene_gt, read_scene_gt_info
    from poseeval.scoring import EvalSettings, evaluate
    from research.front_diagnostics import ceiling, ranking
    from tracker.offline import run_dataset

    root, (csv,) = _tiny(tmp_path)
    out = tmp_path / "cp_Exp-test.csv"
    run_dataset(root, csv, load_preset("const-pose-recall"), out)  # outputs from the first measurement (8 frames)
    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=(0, 1), workers=1)
    tracked, per_frame = (r.summary() for r in evaluate(root, [out, csv], st))
    assert tracked["AR"] > 0
    # the preset's output rule chose among the run's outputs: its point lies on or under their ceiling
    run = ceiling(root, [0, 1], out.with_suffix(".h5"), [tracked["AR"]])
    assert run["max_recall"] >= tracked["AR"] - 1e-9
    assert tracked["precision"] <= run["points"][tracked["AR"]]["precision"] + 1e-9
    # every per-frame estimate taken is one choice of them
    own = ceiling(root, [0, 1], csv, [per_frame["AR"]])
    assert per_frame["precision"] <= own["points"][per_frame["AR"]]["precision"] + 1e-9
    # one estimate per object and image mostly: the bound is the credit the evaluator gives, but for duplicates
    assert per_frame["AR"] - 1e-9 <= own["max_recall"] <= per_frame["AR"] + 0.02, (own, per_frame["AR"])
    # taken in any order the outputs stay under the ceiling; taken by their credit they reach it
    order = ranking(root, [0, 1], out.with_suffix(".h5"), tracked["AR"], csv)
    top = run["points"][tracked["AR"]]["precision"]
    assert order["outputs"] == run["outputs"] and order["ceiling"] == pytest.approx(top, abs=0.01)
    assert order["scores"] and all(v is None or v <= top + 1e-9 for v in order["scores"].values())
    # the scores from the measurements the tracks took are among them (the input CSV given)
    assert {"pixels of the last measurement (most first)", "rotation volume x (1 + rotation residual / 5 deg)"} <= set(
        order["scores"])
    # the true poses of every visible instance: credit 1 each, recall and precision 1
    truth = []
    for sid in (0, 1):
        folder = root / "test" / f"{sid:06d}"
        gt, info = read_scene_gt(folder / "scene_gt.json"), read_scene_gt_info(folder / "scene_gt_info.json")
        truth += [Estimate(sid, im, g.obj_id, 1.0, g.T_co) for im in gt for g, i in zip(gt[im], info[im], strict=True)
                  if i.visib_fract >= 0.05]
    write_results(tmp_path / "truth_Exp-test.csv", truth)
    best = ceiling(root, [0, 1], tmp_path / "truth_Exp-test.csv", [1.0])
    assert best["max_recall"] == pytest.approx(1.0) and best["points"][1.0]["precision"] == pytest.approx(1.0)


def test_a_pooled_row_is_made_of_the_rows_of_its_counts_alone():
    from research.oracle_compare import per_count_rows

    row = {"tracker": "project", "label": "x", "preset": "const-velocity-recall", "run": {"camera": {"sigma_t": 1e-3}},
           "output": {"min_meas": [0, 2, 10], "line_of_sight": 0.5}}
    got = per_count_rows(row)
    assert [n for n, _ in got] == [0, 2, 10]
    # count 0 is the row without a count (the reference row's sweep), the others carry theirs; nothing else changes
    assert got[0][1] == {k: v for k, v in row.items() if k != "output"} | {"output": {"line_of_sight": 0.5}}
    assert got[2][1]["output"] == {"line_of_sight": 0.5, "min_meas": 10} and got[2][1]["run"] == row["run"]
    plain = {"tracker": "project", "preset": "p", "output": {"min_meas": [0, 5]}}
    assert per_count_rows(plain)[0] == (0, {"tracker": "project", "preset": "p"})
    assert per_count_rows({"tracker": "authors"}) == [(0, {"tracker": "authors"})]


def test_rivals_count_every_wrong_output_and_find_an_object_the_estimator_always_flips(tmp_path):
    import shutil
    from dataclasses import replace

    from posebop.formats.sidecar import sidecar_path
    from posebop.models import read_models_info
    from posebop.results import read_results, write_results
    from research.front_diagnostics import rivals
    from tracker.offline import run_dataset

    root, (csv,) = _tiny(tmp_path)
    rows = read_results(csv)[0]
    obj = rows[0].obj_id
    info = read_models_info(root / "models" / "models_info.json")[obj]
    # half a turn about the object's shortest axis: a box seen from the front looks alike, every model point but
    # those on that axis moves, the farthest by more than any MSSD threshold (at most half the diameter)
    flip = np.eye(4)
    flip[:3, :3] = -np.eye(3)
    axis = int(np.argmin(info.bbox_size))
    flip[axis, axis] = 1.0
    flipped = tmp_path / "flipped_Exp-test.csv"
    write_results(flipped, [replace(e, T_co=np.asarray(e.T_co) @ flip) if e.obj_id == obj else e for e in rows])
    shutil.copy(sidecar_path(csv), sidecar_path(flipped))
    got = {}
    for name, source in (("measured", csv), ("flipped", flipped)):
        out = tmp_path / f"run-{name}_Exp-test.csv"
        run_dataset(root, source, load_preset("const-pose-recall"), out)
        got[name] = rivals(root, [0, 1], out.with_suffix(".h5"), source)
    for res in got.values():
        # every wrong output is counted once by why it was output and once by its (scene, object)
        assert sum(res["kinds"].values()) == res["wrong"] == sum(o["wrong_outputs"] for o in res["objects"])
        assert 0 <= res["wrong"] <= res["outputs"] and 0.0 <= res["mssd_gain"] <= 1.0
        for side in ("wrong", "credited"):  # of the outputs with a rival the other way round, some had more pixels
            assert 0 <= res["pixels"].get(f"{side} outputs: that state with more pixels", 0) <= res["pixels"].get(
                f"{side} outputs with a confident {'credited' if side == 'wrong' else 'wrong'} state left out", 0)
    mine = [o for o in got["flipped"]["objects"] if o["obj_id"] == obj]
    # the estimator is wrong on every estimate of that object, and so is every output of it: no credited state
    # of it was there to choose instead
    assert mine and all(o["per_frame_wrong_share"] == 1.0 for o in mine)
    before = sum(o["wrong_outputs"] for o in got["measured"]["objects"] if o["obj_id"] == obj)
    assert sum(o["wrong_outputs"] for o in mine) > before
    assert got["flipped"]["kinds"]["no state of it there with credit that was not output"] >= sum(
        o["wrong_outputs"] for o in mine)
    for res in got.values():  # every output of an image with an instance of its object, once per (scene, object)
        assert sum(p["wrong_outputs"] for p in res["pairs"]) == res["wrong"]
        assert sum(v["pairs"] for v in res["split"].values()) == sum(
            1 for p in res["pairs"] if p["outputs"] and p["per_frame_wrong_share"] is not None)
    flipped_pairs = [p for p in got["flipped"]["pairs"] if p["obj_id"] == obj and p["outputs"]]
    assert flipped_pairs and all(p["wrong_outputs"] == p["outputs"] for p in flipped_pairs)
    from research.front_diagnostics import rivals_figure

    png = rivals_figure(got["flipped"], tmp_path / "rivals.png", "flipped")
    assert png.stat().st_size > 1000


def test_lookahead_at_lag_zero_is_the_trackers_output_and_later_lags_move_only_measured_states(tmp_path):
    from posebop.results import read_results
    from poseeval.scoring import EvalSettings, evaluate
    from research.front_diagnostics import lookahead, lookahead_estimates
    from tracker.offline import run_dataset

    root, (csv,) = _tiny(tmp_path)
    cfg = load_preset("const-pose-recall")
    run_dataset(root, csv, cfg, tmp_path / "cp_Exp-test.csv")
    ran = read_results(tmp_path / "cp_Exp-test.csv")[0]
    ests = lookahead_estimates(root, [0, 1], csv, cfg, [0, 3])
    assert len(ests[0]) == len(ests[3]) == len(ran) > 0
    for a, b, c in zip(ran, ests[0], ests[3], strict=True):
        assert (a.scene_id, a.im_id, a.obj_id, a.score) == (b.scene_id, b.im_id, b.obj_id, b.score) == (
            c.scene_id, c.im_id, c.obj_id, c.score)
        np.testing.assert_allclose(b.T_co, a.T_co, atol=1e-6)  # the CSV's rounding
    # the smoother moves states it saw again with later measurements
    assert any(not np.allclose(b.T_co, c.T_co) for b, c in zip(ests[0], ests[3], strict=True))
    rows = lookahead(root, [0, 1], csv, cfg, [0, 3])
    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=(0, 1), workers=1)
    (own,) = (r.summary() for r in evaluate(root, [tmp_path / "cp_Exp-test.csv"], st))
    assert [r["lag"] for r in rows] == [0, 3]
    assert rows[0]["AR"] == pytest.approx(own["AR"], abs=1e-3) and rows[0]["precision"] == pytest.approx(
        own["precision"], abs=1e-3)


@pytest.mark.parametrize("argv, names", [
    (["rivals", "DATA", "0,1", "missing.h5", "x.csv"], "missing.h5"),
    (["ranking", "DATA", "0,x", "run.h5", "--recall", "0.5"], "'0,x'"),
    (["lookahead", "DATA", "0", "x.csv", "--preset", "const-pose-recall", "--lags", "-1"], "--lags"),
])
def test_front_diagnostics_refuse_bad_input_in_one_line(tmp_path, capsys, argv, names):
    from research.front_diagnostics import main

    for name in ("run.h5", "x.csv"):
        (tmp_path / name).write_text("")
    (tmp_path / "DATA").mkdir()
    argv = [str(tmp_path / a) if a in ("DATA", "run.h5", "x.csv", "missing.h5") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("front_diagnostics: ") and names in err
