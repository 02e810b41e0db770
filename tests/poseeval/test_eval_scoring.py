"""End-to-end scoring on a tiny rendered dataset: GT scores 1/1, extra, missing and mis-ordered estimates change
recall and precision by the expected amounts; bad rows and missing files are reported."""

import json
import shutil

import numpy as np
import pytest
from evaldata import gt_estimates, make_dataset

from posebop.errors import BopFormatError
from posebop.results import Estimate, write_results
from posebop.scene import GtInfo, read_scene_gt_info, write_scene_gt_info
from poseeval.dataset import DatasetError
from poseeval.scoring import EvalSettings, evaluate

N_SCENES, N_IMAGES, N_OBJ = 2, 3, 3
N = N_SCENES * N_IMAGES * N_OBJ


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("evalds")
    data = make_dataset(root, n_scenes=N_SCENES, n_images=N_IMAGES)
    return root, data


def _run(root, ests, **kw):
    return evaluate(root, [("m", ests)], EvalSettings(**kw))[0].summary()


def _shifted(e: Estimate, dx: float, score: float | None = None) -> Estimate:
    T = e.T_co.copy()
    T[0, 3] += dx
    return Estimate(e.scene_id, e.im_id, e.obj_id, e.score if score is None else score, T, e.time)


def test_gt_scores_recall_and_precision_one(ds):
    root, data = ds
    s = _run(root, gt_estimates(data["gt"]))
    assert s["targets"] == N and s["submitted"] == N
    for k in ("AR", "precision", "AR_vsd", "AR_mssd", "AR_mspd", "precision_vsd", "precision_mssd", "precision_mspd"):
        assert s[k] == pytest.approx(1.0), k
    assert len(s["curves"]["vsd"]["recall"]) == 100
    assert set(s["per_object"]) == {1, 2, 3} and set(s["per_scene"]) == {1, 2}


def test_extra_wrong_estimate_per_image_lowers_precision_only(ds):
    root, data = ds
    n_img = N_SCENES * N_IMAGES
    base = gt_estimates(data["gt"], score=0.9)
    # (a) an object that is not in the image (obj 4); (b) a wrong duplicate of obj 1 with a lower score
    absent = [Estimate(sid, im, 4, 0.95, base[0].T_co, 0.1) for sid in data["gt"] for im in data["gt"][sid]]
    dup = [_shifted(e, 0.2, score=0.1) for e in base if e.obj_id == 1]
    for extra in (absent, dup):
        s = _run(root, base + extra)
        assert s["AR"] == pytest.approx(1.0)
        assert s["submitted"] == N + n_img
        for m in ("vsd", "mssd", "mspd"):
            assert s[f"precision_{m}"] == pytest.approx(N / (N + n_img))


def test_missing_estimate_lowers_recall(ds):
    root, data = ds
    ests = gt_estimates(data["gt"])[1:]
    s = _run(root, ests)
    assert s["AR"] == pytest.approx((N - 1) / N)
    assert s["precision"] == pytest.approx(1.0)
    assert s["per_object"][1]["AR"] == pytest.approx((N / N_OBJ - 1) / (N / N_OBJ))


def test_score_order_beyond_inst_count(ds):
    root, data = ds
    base = gt_estimates(data["gt"], score=0.5)
    first = base[0]
    wrong = _shifted(first, 0.3)
    # wrong estimate scored higher: only it is evaluated (inst_count 1), the correct one is beyond n_top
    ests = [Estimate(wrong.scene_id, wrong.im_id, wrong.obj_id, 0.9, wrong.T_co, 0.1)] + base
    s = _run(root, ests)
    assert s["AR"] == pytest.approx((N - 1) / N)
    assert s["precision"] == pytest.approx((N - 1) / (N + 1))
    # correct estimate scored higher: full recall
    ests = [Estimate(wrong.scene_id, wrong.im_id, wrong.obj_id, 0.1, wrong.T_co, 0.1)] + base
    s = _run(root, ests)
    assert s["AR"] == pytest.approx(1.0)
    assert s["precision"] == pytest.approx(N / (N + 1))


def test_known_mssd_offset(ds):
    root, data = ds
    infos = data["infos"]
    # every estimate shifted by 7 % of its diameter: MSSD 0.07 d is correct at thresholds 0.10 .. 0.50 (9 of 10)
    ests = [_shifted(e, 0.07 * infos[e.obj_id].diameter) for e in gt_estimates(data["gt"])]
    s = _run(root, ests, metrics=("mssd",))
    assert s["AR_mssd"] == pytest.approx(0.9)
    assert s["precision_mssd"] == pytest.approx(0.9)


def test_low_visibility_instances_are_not_targets(tmp_path):
    root = tmp_path / "ds"
    data = make_dataset(root, n_scenes=1, n_images=2)
    p = root / "test" / "000001" / "scene_gt_info.json"
    info = read_scene_gt_info(p)
    g = info[0][1]
    info[0][1] = GtInfo(g.bbox_obj, g.bbox_visib, g.px_count_all, g.px_count_valid, 1, 0.01)
    write_scene_gt_info(p, info)
    ests = gt_estimates(data["gt"])
    s = _run(root, ests, metrics=("mssd",))
    assert s["targets"] == 5 and s["submitted"] == 5  # the estimate of the 1 % visible instance is ignored
    assert s["AR"] == pytest.approx(1.0) and s["precision"] == pytest.approx(1.0)
    s0 = _run(root, ests, metrics=("mssd",), visib_min=0.0)
    assert s0["targets"] == 6 and s0["AR"] == pytest.approx(1.0)
    # an estimate of an absent object is still a false positive; a missing one for the hidden instance costs nothing
    s1 = _run(root, [e for e in ests if not (e.im_id == 0 and e.obj_id == data["gt"][1][0][1].obj_id)],
              metrics=("mssd",))
    assert s1["AR"] == pytest.approx(1.0) and s1["targets"] == 5


def test_bop19_targets_file_and_workers(ds):
    root, data = ds
    ests = gt_estimates(data["gt"])
    s = _run(root, ests, targets="bop19", metrics=("vsd", "mspd"))
    assert s["AR"] == pytest.approx(1.0) and s["precision"] == pytest.approx(1.0)
    one = _run(root, ests[2:] + [_shifted(ests[0], 0.01)], metrics=("vsd", "mssd", "mspd"))
    two = _run(root, ests[2:] + [_shifted(ests[0], 0.01)], metrics=("vsd", "mssd", "mspd"), workers=2)
    assert one["AR"] == pytest.approx(two["AR"]) and one["precision"] == pytest.approx(two["precision"])
    assert one["curves"] == two["curves"]


def test_a_scene_scored_in_parts_gives_the_one_pass_result(ds):
    # two workers score each scene in parts of its images (three parts of three images here): every figure and
    # count, per object and per scene, and the estimates on images outside the evaluated set, as in one pass
    root, data = ds
    ests = gt_estimates(data["gt"], score=0.8)
    ests += [_shifted(e, 0.004 * (k % 5), score=0.1 + 0.01 * k) for k, e in enumerate(ests)]  # near and far copies
    ests += [_shifted(e, 0.3, score=0.95) for e in ests[:4]]
    for targets in ("all", "bop19"):
        settings = {"targets": targets, "metrics": ("vsd", "mssd", "mspd")}
        one = evaluate(root, [("m", ests), ("n", ests[::2])], EvalSettings(**settings))
        two = evaluate(root, [("m", ests), ("n", ests[::2])], EvalSettings(**settings, workers=2))
        for a, b in zip(one, two, strict=True):
            assert a.counts == b.counts
            assert a.summary() == b.summary()
            assert list(a.tallies) == list(b.tallies)


def _write_bad_csv(path, good):
    write_results(path, good)
    lines = path.read_text().splitlines()
    R = "1 0 0 0 1 0 0 0 1"
    lines += [
        "1,0,1,0.5,1 0 0,0 0 400,0.1",                       # line n+1: R has 3 values
        f"1,0,1,0.5,{R},nan 0 400,0.1",                        # NaN
        "1,0,1,0.5,2 0 0 0 1 0 0 0 1,0 0 400,0.1",           # not a rotation
        f"1,0,99,0.5,{R},0 0 400,0.1",                         # unknown object
        f"1,77,1,0.5,{R},0 0 400,0.1",                         # unknown image
        f"9,0,1,0.5,{R},0 0 400,0.1",                          # unknown scene
        "1,0,1,0.5",                                           # too few columns
    ]
    path.write_text("\n".join(lines) + "\n")
    return len(good) + 2  # first bad line number


def test_bad_rows_reported_with_line_numbers(ds, tmp_path):
    root, data = ds
    good = gt_estimates(data["gt"])
    path = tmp_path / "bad_evalds-test.csv"
    first = _write_bad_csv(path, good)
    res = evaluate(root, [path], EvalSettings(metrics=("mssd",)))[0]
    assert [n for n, _ in res.problems] == list(range(first, first + 7))
    msgs = dict(res.problems)
    assert "unknown obj_id 99" in msgs[first + 3] and "unknown im_id 77" in msgs[first + 4]
    assert "unknown scene_id 9" in msgs[first + 5] and "NaN" in msgs[first + 1]
    assert res.counts["skipped"] == 7 and res.counts["rows"] == len(good) + 7
    assert res.summary()["AR"] == pytest.approx(1.0) and res.summary()["precision"] == pytest.approx(1.0)
    with pytest.raises(BopFormatError, match=f"line {first}"):
        evaluate(root, [path], EvalSettings(metrics=("mssd",), strict=True))


def test_missing_dataset_files_are_named(ds, tmp_path):
    root, data = ds
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    (copy / "test" / "000002" / "depth" / "000001.png").unlink()
    (copy / "models" / "obj_000003.ply").unlink()
    ests = gt_estimates(data["gt"])
    with pytest.raises(DatasetError) as exc:
        evaluate(copy, [("m", ests)], EvalSettings())
    assert "obj_000003.ply" in str(exc.value)
    (copy / "models" / "obj_000003.ply").write_bytes((root / "models" / "obj_000003.ply").read_bytes())
    with pytest.raises(DatasetError, match="000002/depth/000001.png"):
        evaluate(copy, [("m", ests)], EvalSettings())
    assert evaluate(copy, [("m", ests)], EvalSettings(metrics=("mssd",)))[0].summary()["AR"] == 1.0
    (copy / "test" / "000001" / "scene_gt_info.json").unlink()
    with pytest.raises(DatasetError, match="000001/scene_gt_info.json"):
        evaluate(copy, [("m", ests)], EvalSettings(metrics=("mssd",)))


def test_cli_comparison_table_and_json(ds, tmp_path, capsys):
    from poseeval.__main__ import main

    root, data = ds
    a = tmp_path / "gt_evalds-test.csv"
    b = tmp_path / "noisy_evalds-test.csv"
    write_results(a, gt_estimates(data["gt"]))
    write_results(b, [_shifted(e, 0.004) for e in gt_estimates(data["gt"])][1:])
    out = tmp_path / "report.json"
    rc = main(["eval", str(root), str(a), str(b), "--out", str(out), "--metrics", "vsd,mssd,mspd"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "| gt " in text and "| noisy " in text and "AR VSD" in text
    header = next(line for line in text.splitlines() if line.startswith("| method"))
    assert "| precision |" in header and "| precision MSSD |" in header and "AP" not in header  # not avg. precision
    rep = json.loads(out.read_text())
    assert "precision_vsd" in rep["results"][0]["summary"] and not any("AP" in k for k in rep["results"][0]["summary"])
    assert [r["name"] for r in rep["results"]] == ["gt", "noisy"]
    assert rep["results"][0]["summary"]["AR"] == 1.0
    assert 0 < rep["results"][1]["summary"]["AR"] < 1
    assert main(["eval", str(tmp_path / "nope"), str(a)]) == 2  # bad input, not "found problems"
    assert main(["eval", str(root), str(a), "--metrics", "vsd,foo"]) == 2
    assert np.isfinite(rep["results"][1]["summary"]["precision"])


def test_scenes_with_different_objects_share_one_renderer(tmp_path):
    root = tmp_path / "ds2"
    data = make_dataset(root, n_scenes=2, n_images=2, scene_objs={1: (1, 2), 2: (3, 4)})
    s = _run(root, gt_estimates(data["gt"]), metrics=("vsd",))
    assert s["targets"] == 8 and s["AR"] == pytest.approx(1.0) and s["precision"] == pytest.approx(1.0)
    assert set(s["per_object"]) == {1, 2, 3, 4}
