"""The RGB estimator on a tiny real rendered scene (one textured object among two candidate models, 320 x 240):
pose accuracy, absent / hidden objects, the CSV + sidecar read by the tracker and the evaluator unchanged, bad
input (no RGB, untextured models, a template set of other models)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from posebop.images import read_mask, read_rgb
from posebop.results import read_results
from posebop.scene import read_camera_json, read_scene_gt
from posecore.geometry import relative_rotation_angle
from poseestimate.cli import main as estimate_main
from poseestimate.templates import TemplateSettings, build_templates, load_templates, save_templates
from tests.poseestimate.helpers import restrict_models, tiny_static

OBJ = 9  # GranolaBars: a large printed box
CANDIDATES = (6, 9)
SETTINGS = TemplateSettings(views=40)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return tiny_static(tmp_path_factory.mktemp("est") / "TinyEst", 3, (OBJ,), CANDIDATES)


@pytest.fixture(scope="module")
def templates(tiny, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("tpl") / "tpl.npz"
    save_templates(path, build_templates(tiny / "models", SETTINGS))
    return path


@pytest.fixture(scope="module")
def estimator(tiny, templates):
    from poseestimate.rgb import RgbEstimator
    from poserender.library import load_models

    cam = read_camera_json(tiny / "camera.json")
    est = RgbEstimator(load_templates(templates), load_models(tiny / "models", CANDIDATES), cam.K, cam.width,
                       cam.height)
    yield est
    est.close()


def test_templates_built_in_parallel_are_the_same_set(tiny, templates):
    """One model per worker process: the same features, points and poses as one process."""
    ts, par = load_templates(templates), build_templates(tiny / "models", SETTINGS, workers=2)
    assert par.fingerprint == ts.fingerprint
    for k in ("desc", "pts", "obj", "view", "obj_ids", "T_co"):
        assert np.array_equal(getattr(par, k), getattr(ts, k)), k


def _scene(tiny):
    return tiny / "test" / "000000"


def test_templates_cover_every_model(templates):
    ts = load_templates(templates)
    assert sorted(ts.obj_ids.tolist()) == list(CANDIDATES)
    assert ts.T_co.shape == (2, SETTINGS.views, 4, 4)
    for oid in CANDIDATES:
        assert (ts.obj == oid).sum() > 20 * SETTINGS.views  # the procedural labels carry texture enough for SIFT
    # each feature's model point lies on the model (inside its box, with a margin)
    assert np.abs(ts.pts).max() < 0.15


def test_recovers_the_pose_within_mm_and_degrees(tiny, estimator):
    gt = read_scene_gt(_scene(tiny) / "scene_gt.json")
    for im in range(3):
        ests = estimator.estimate(read_rgb(_scene(tiny) / "rgb" / f"{im:06d}.png"))
        assert [e.obj_id for e in ests] == [OBJ], f"image {im}: {[(e.obj_id, e.score) for e in ests]}"
        e, g = ests[0], gt[im][0].T_co
        assert np.linalg.norm(e.T_co[:3, 3] - g[:3, 3]) < 0.005  # 5 mm
        assert np.degrees(relative_rotation_angle(e.T_co[:3, :3], g[:3, :3])) < 2.0
        assert e.score > 0.5 and e.inliers >= 20
        assert e.n_px > 1000 and e.bbox[2] > 20


def test_absent_or_hidden_object_gives_no_estimate(tiny, estimator):
    rgb = read_rgb(_scene(tiny) / "rgb" / "000000.png")
    assert estimator.estimate(np.full_like(rgb, 128)) == []  # an empty frame: nothing, no crash
    # the object painted over with the table's mean colour: no estimate, or only a low-scored one
    mask = read_mask(_scene(tiny) / "mask" / "000000_000000.png") > 0
    hidden = rgb.copy()
    hidden[mask] = rgb[~mask].mean(axis=0).astype(np.uint8)
    assert all(e.score < 0.3 for e in estimator.estimate(hidden))


def test_cli_output_is_read_by_tracker_and_eval(tiny, templates, tmp_path, capsys):
    from tracker.cli import main as tracker_main

    out = tmp_path / "est"
    assert estimate_main(["run", str(tiny), "--method", "sift", "--out", str(out), "--templates",
                          str(templates), "-q"]) == 0
    csv = out / "sift_TinyEst-test.csv"
    side = out / "sift_TinyEst-test.sidecar.json"
    rows, _ = read_results(csv)
    assert len(rows) == 3 and {r.obj_id for r in rows} == {OBJ}
    assert all(r.time > 0 for r in rows)
    data = json.loads(side.read_text())
    assert data["rows"] == 3 and min(data["columns"]["n_px"]) > 1000
    assert not any(p.name.startswith(".") for p in out.iterdir())  # the part files are gone
    tracked = tmp_path / "trk" / "constpose_TinyEst-test.csv"
    assert tracker_main(["run", str(tiny), "--detections", str(csv), "--preset", "const-pose-recall",
                         "--out", str(tracked), "-q"]) == 0
    assert tracker_main(["eval", str(tiny), str(csv), str(tracked)]) == 0
    table = capsys.readouterr().out
    assert "sift" in table


def test_bad_input(tiny, templates, tmp_path, capsys):
    # a template set built for other models (here: one model fewer) is refused by its fingerprint
    other = tmp_path / "Other"
    shutil.copytree(tiny, other)
    restrict_models(other / "models", (OBJ,))
    assert estimate_main(["run", str(other), "--out", str(tmp_path / "o1"), "--templates", str(templates)]) == 2
    assert "built for other models" in capsys.readouterr().err
    # models without textures
    untextured = tmp_path / "Untextured"
    shutil.copytree(tiny, untextured)
    (untextured / "models" / f"obj_{OBJ:06d}.png").unlink()
    assert estimate_main(["run", str(untextured), "--out", str(tmp_path / "o2"),
                          "--templates", str(tmp_path / "t2.npz")]) == 2
    err = capsys.readouterr().err
    assert "without a texture" in err and f"obj_{OBJ:06d}.ply" in err
    # a dataset without RGB images
    no_rgb = tmp_path / "NoRgb"
    shutil.copytree(tiny, no_rgb)
    shutil.rmtree(no_rgb / "test" / "000000" / "rgb")
    assert estimate_main(["run", str(no_rgb), "--out", str(tmp_path / "o3"), "--templates", str(templates)]) == 2
    assert "RGB images missing" in capsys.readouterr().err
    # a file that is not a template set
    junk = tmp_path / "junk.npz"
    junk.write_text("not npz")
    assert estimate_main(["run", str(tiny), "--out", str(tmp_path / "o4"), "--templates", str(junk)]) == 2
    assert "not a readable template set" in capsys.readouterr().err
    for name in ("o1", "o2", "o3", "o4"):
        assert not (tmp_path / name).exists() or not any((tmp_path / name).iterdir())


def test_interrupted_run_resumes_to_the_same_estimates(tiny, templates, tmp_path):
    from poseestimate.dataset import _Job, _run_scene, estimate_dataset
    from poseestimate.rgb import RgbSettings

    calls: list[tuple[int, int]] = []
    fresh = estimate_dataset(tiny, tmp_path / "a", templates=templates, progress=lambda d, t: calls.append((d, t)))
    assert fresh.resumed == 0 and fresh.rows == 3
    assert calls == [(0, 3), (1, 3), (2, 3), (3, 3)]  # per frame, not per scene (a 1-scene run moves)
    # an interrupted run: scene 0 finished (its part file written), the merge never happened
    parts = tmp_path / "b" / f".{fresh.csv.stem}.parts"
    parts.mkdir(parents=True)
    from posebop.layout import DatasetLayout

    _run_scene(_Job(DatasetLayout(tiny), 0, templates, RgbSettings(), parts / "000000.json"))
    resumed = estimate_dataset(tiny, tmp_path / "b", templates=templates)
    assert resumed.resumed == 1 and not parts.exists()
    a, _ = read_results(fresh.csv)
    b, _ = read_results(resumed.csv)
    # everything but the measured time repeats exactly: the estimator is deterministic
    key = lambda r: (r.scene_id, r.im_id, r.obj_id, r.score)  # noqa: E731
    assert [key(r) for r in a] == [key(r) for r in b]
    assert all(np.array_equal(x.T_co, y.T_co) for x, y in zip(a, b, strict=True))
    sa, sb = (json.loads(p.read_text())["columns"] for p in (fresh.sidecar, resumed.sidecar))
    assert sa == sb


@pytest.mark.ray
def test_engine_ray_gives_the_local_estimates(tiny, templates, tmp_path):
    """``estimate run --engine ray`` (a local Ray instance started by the command) writes the local run's
    estimates and sidecar: one Ray task per scene, each writing its part file into the shared output folder."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'temporal-pose[ray]'); make install "
                                      "installs it")
    outs = {}
    for engine in ("local", "ray"):
        out = tmp_path / engine
        assert estimate_main(["run", str(tiny), "--out", str(out), "--templates", str(templates), "-q",
                              "--engine", engine, "--workers", "2"]) == 0
        outs[engine] = out / "sift_TinyEst-test.csv"
    a, _ = read_results(outs["local"])
    b, _ = read_results(outs["ray"])
    key = lambda r: (r.scene_id, r.im_id, r.obj_id, r.score)  # noqa: E731
    assert len(a) == 3 and [key(r) for r in a] == [key(r) for r in b]
    assert all(np.array_equal(x.T_co, y.T_co) for x, y in zip(a, b, strict=True))
    sa, sb = (json.loads(p.with_name(p.stem + ".sidecar.json").read_text())["columns"] for p in outs.values())
    assert sa == sb
    assert not any(p.name.startswith(".") for p in outs["ray"].parent.iterdir())  # no probe or part files left
