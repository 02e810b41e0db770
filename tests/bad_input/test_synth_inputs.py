"""Bad input to ``synth generate``: every case exits 2 with a one-line message that names the file (or the
``--set`` key), the key path or the line, and writes nothing."""

from __future__ import annotations

import filecmp
import shutil
from pathlib import Path

import pytest

from poserender.library import default_models_dir
from synth.cli import main as synth_main
from tests.synth.conftest import TINY


def _generate(tmp_path: Path, capsys, config_text: str, sets: tuple[str, ...] = (),
              out: Path | None = None) -> tuple[int, str, Path]:
    """Run ``synth generate`` in-process on a config file (``config_text``) with ``--set`` overrides; an empty
    file gets the tiny scene's overrides first (they would override the file's keys). Returns (exit code,
    stderr, config path)."""
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(config_text)
    out = out if out is not None else tmp_path / "out"
    args = ["generate", str(cfg), "--out", str(out), "--quiet"]
    for s in (*(() if config_text else TINY), *sets):
        args += ["--set", s]
    try:
        code = synth_main(args)
    except SystemExit as exc:  # argparse, or a main() that exits itself
        code = exc.code
    return code, capsys.readouterr().err, cfg


# (config file text, --set overrides, what the message must name besides the file)
CASES = {
    # non-finite numbers: a NaN passes every range comparison, so each float field must refuse it
    "nan cx in the file": ("scene:\n  camera:\n    intrinsics: {cx: .nan}\n", (), "scene.camera.intrinsics.cx"),
    "nan cx in --set": ("", ("scene.camera.intrinsics.cx=.nan",), "scene.camera.intrinsics.cx"),
    "nan radius": ("", ("scene.camera.trajectory.radius=.nan",), "scene.camera.trajectory.radius"),
    "inf fps": ("", ("scene.fps=.inf",), "scene.fps"),
    "minus inf fx": ("", ("scene.camera.intrinsics.fx=-.inf",), "scene.camera.intrinsics.fx"),
    "nan in an unbounded list": ("", ("scene.occluders.offset=[.nan, 0.0]",), "scene.occluders.offset[0]"),
    "inf camera target": ("", ("scene.camera.trajectory.target=[0, 0, .inf]",),
                          "scene.camera.trajectory.target[2]"),
    "nan pose noise": ("", ("scene.camera.trajectory.measured_noise.sigma_t=.nan",),
                       "scene.camera.trajectory.measured_noise.sigma_t"),
    "nan exposure": ("", ("scene.blur.exposure_s=.nan",), "scene.blur.exposure_s"),
    "inf dmp alpha": ("", ("scene.objects.dmp.alpha=.inf",), "scene.objects.dmp.alpha"),
    "nan seed": ("", ("seed=.nan",), "seed"),
    # YAML syntax and duplicated keys
    "unclosed list in --set": ("", ("scene.objects.count=[3,",), "--set scene.objects.count"),
    "unclosed list in file": ("scene:\n  frames: [8\n  fps: 30\n", (), ":3:"),
    "tab indentation": ("scene:\n\tframes: 3\n", (), ":2:"),
    "duplicated key": ("scene:\n  frames: 8\n  fps: 30\n  frames: 9\n", (), ":4: duplicate key 'frames'"),
    "duplicated top-level key": ("seed: 1\nname: X\nseed: 2\n", (), ":3: duplicate key 'seed'"),
    "duplicated key in --set": ("", ("scene.blur={fraction: 0.1, fraction: 0.2}",),
                                "--set scene.blur: duplicate key 'fraction'"),
    # values inside their ranges but meaningless together
    "principal point off the image": ("", ("scene.camera.intrinsics.cx=-1e6",), "scene.camera.intrinsics.cx"),
    "cy at the image height": ("", ("scene.camera.intrinsics.cy=120",), "scene.camera.intrinsics.cy"),
    "depth scale saturating": ("", ("scene.render.depth_scale=0.001",), "scene.render.depth_scale"),
    "occluder interval ends first": ("", ("scene.occluders={count: 1, intervals: [[0.2, 0.1]]}",),
                                     "scene.occluders.intervals[0]"),
    "occluder interval after the scene": ("", ("scene.occluders={count: 1, intervals: [[5.0, 6.0]]}",),
                                          "scene.occluders.intervals[0]"),
    "occluder duration min > max": ("", ("scene.occluders.duration_s=[3.0, 1.0]",), "scene.occluders.duration_s"),
    "light intensity min > max": ("", ("scene.lighting.intensity=[0.9, 0.1]",), "scene.lighting.intensity"),
    "elevation min > max": ("", ("scene.camera.trajectory.elevation_deg=[60, 30]",),
                            "scene.camera.trajectory.elevation_deg"),
    "object count min > max": ("", ("scene.objects.count=[5, 2]",), "scene.objects.count"),
    "workspace min above max": ("", ("scene.objects.workspace=[[0, 0, 0.7], [0.2, 0.2, 0.3]]",),
                                "scene.objects.workspace"),
    "robot frequencies min > max": ("", ("scene.camera.trajectory.robot={min_frequency_hz: 1, max_frequency_hz: "
                                         "0.5}",), "scene.camera.trajectory.robot.min_frequency_hz"),
    "robot looks at itself": ("", ("scene.camera.trajectory.robot={camera_position: [0, 0, 1], look_at: [0, 0, "
                                   "1]}",), "scene.camera.trajectory.robot.look_at"),
    "split that is a path": ("", ("split=a/b",), "split"),
    "empty split": ("", ("split=''",), "split"),
    "colour above 1": ("", ("scene.occluders.rgba=[2.0, 0, 0, 1]",), "scene.occluders.rgba[0]"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_config_exits_2_names_file_and_key_and_writes_nothing(tmp_path, capsys, name):
    text, sets, named = CASES[name]
    code, err, cfg = _generate(tmp_path, capsys, text, sets)
    assert code == 2, err
    line = err.strip()
    assert "\n" not in line and "Traceback" not in line
    assert str(cfg) in line and named in line, line
    assert not (tmp_path / "out").exists()


def test_out_under_a_regular_file_exits_2_and_writes_nothing(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    code, err, _ = _generate(tmp_path, capsys, "", out=blocker / "data")
    assert code == 2 and "\n" not in err.strip()
    assert f"{blocker} is a file" in err
    assert blocker.read_text() == "not a folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "bad.yaml"]


def test_geometric_symmetries_without_their_file_exits_2_and_writes_nothing(tmp_path, capsys):
    models = tmp_path / "models"
    shutil.copytree(default_models_dir(), models)
    (models / "models_info_geometric.json").unlink()
    code, err, cfg = _generate(tmp_path, capsys, f"models_dir: {models}\nsymmetries: geometric\n")
    assert code == 2 and str(cfg) in err and "symmetries" in err and "models_info_geometric.json" in err
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished tiny dataset, made through the CLI."""
    root = tmp_path_factory.mktemp("finished")
    args = ["generate", str(root / "c.yaml"), "--out", str(root / "data"), "--quiet"]
    (root / "c.yaml").write_text("")
    for s in TINY:
        args += ["--set", s]
    assert synth_main(args) == 0
    return root / "data"


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("sets, named", [
    (("seed=4",), "seed: 3 -> 4"),
    (("scene.camera.intrinsics={width: 320, height: 240, fx: 307.1, fy: 307.1, cx: 162.9, cy: 119.2}",),
     "scene.camera.intrinsics.width: 160 -> 320"),
    (("scene.frames=4",), "scene.frames: 3 -> 4"),
])
@pytest.mark.parametrize("legacy", [False, True], ids=["fingerprint", "dataset_config.yaml"])
def test_resuming_with_another_configuration_exits_2_names_the_keys_and_changes_nothing(
        finished, tmp_path, capsys, sets, named, legacy):
    data = tmp_path / "data"
    shutil.copytree(finished, data)
    if legacy:  # a folder written before fingerprints existed: compared with its dataset_config.yaml
        (data / "dataset_fingerprint.json").unlink()
    before = _snapshot(data)
    code, err, _ = _generate(tmp_path, capsys, "", sets, out=data)
    assert code == 2 and "\n" not in err.strip()
    assert str(data) in err and named in err and "--overwrite" in err
    assert ("dataset_config.yaml" in err) == legacy
    assert _snapshot(data) == before


def test_resuming_with_more_scenes_keeps_the_finished_ones(finished, tmp_path, capsys):
    data = tmp_path / "data"
    shutil.copytree(finished, data)
    code, err, _ = _generate(tmp_path, capsys, "", ("scenes=2",), out=data)
    assert code == 0, err
    assert sorted(p.name for p in (data / "test").iterdir()) == ["000000", "000001"]
    _, mismatch, errors = filecmp.cmpfiles(finished / "test/000000", data / "test/000000",
                                           ["scene_gt.json", "scene_camera.json", "rgb/000000.png"], shallow=False)
    assert mismatch == [] and errors == []


def test_overwrite_replaces_a_folder_made_with_another_configuration(finished, tmp_path, capsys):
    data = tmp_path / "data"
    shutil.copytree(finished, data)
    code, err, _ = _generate(tmp_path, capsys, "", ("seed=4",), out=data)
    assert code == 2
    cfg = tmp_path / "bad.yaml"
    args = ["generate", str(cfg), "--out", str(data), "--quiet", "--overwrite"]
    for s in (*TINY, "seed=4"):
        args += ["--set", s]
    assert synth_main(args) == 0
    assert (data / "test/000000/scene_gt.json").read_bytes() != (finished / "test/000000/scene_gt.json").read_bytes()
    code, err, _ = _generate(tmp_path, capsys, "", ("seed=4",), out=data)  # and now resumes with the new one
    assert code == 0, err


def test_resume_compares_the_content_of_the_models_folder_not_its_path(tmp_path, capsys):
    models = tmp_path / "models-a"
    shutil.copytree(default_models_dir(), models)
    data = tmp_path / "data"
    assert _generate(tmp_path, capsys, "", (f"models_dir={models}",), out=data)[0] == 0
    moved = tmp_path / "models-b"
    models.rename(moved)  # same files elsewhere: the same dataset
    code, err, _ = _generate(tmp_path, capsys, "", (f"models_dir={moved}",), out=data)
    assert code == 0, err
    info = moved / "models_info.json"
    info.write_text(info.read_text() + "\n")  # other bytes: scenes rendered from it may differ
    before = _snapshot(data)
    code, err, _ = _generate(tmp_path, capsys, "", (f"models_dir={moved}",), out=data)
    assert code == 2 and "models_dir: other file content" in err
    assert _snapshot(data) == before


def test_a_fingerprint_from_an_older_version_without_a_new_key_still_resumes(finished, tmp_path, capsys):
    import json

    data = tmp_path / "data"
    shutil.copytree(finished, data)
    fp = json.loads((data / "dataset_fingerprint.json").read_text())
    del fp["config"]["scene"]["occluders"]["jitter"]  # as if the key had been added since, at its default
    (data / "dataset_fingerprint.json").write_text(json.dumps(fp))
    code, err, _ = _generate(tmp_path, capsys, "", ("scenes=2",), out=data)
    assert code == 0, err
