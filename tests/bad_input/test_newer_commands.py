"""Bad input to the newer commands (``estimate``, ``synth view/stats``, ``tracker view/viz/fit-covariance``,
``python -m poseeval eval``) held to the older ones' standard: one line naming the file or option, exit 2,
nothing written; inputs of another dataset refused rather than drawn or used; rows that are skipped counted.

Two real tiny datasets (MuJoCo render, 160x120, 3 frames, one scene) that differ only by their seed, so that the
image and object ids of one are valid ids of the other: only their camera paths tell them apart."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from posebop.formats.sidecar import read_sidecar, sidecar_path
from posebop.scene import CAMERA_PATH_TOL_M, read_scene_camera
from poseestimate.cli import main as estimate_main
from poseeval.__main__ import main as poseeval_main
from synth.cli import main as synth_main
from tests.synth.conftest import tiny_config
from tracker.cli import main as tracker_main

PRESET = "const-pose-recall"


def _make(root: Path, name: str, seed: int) -> tuple[Path, Path, Path]:
    """(dataset, estimates CSV with sidecar, tracker output CSV with its HDF5)."""
    from synth.generate import generate_dataset
    from synth.measure import load_profile, measure_dataset

    ds = root / name
    generate_dataset(tiny_config(f"seed={seed}"), ds, workers=1, progress=False)
    rep = measure_dataset(ds, load_profile("cosypose-ar1"), root / f"det-{name}", seed=0, progress=False)
    tracked = root / f"tracked-{name}" / f"tracker_{name}-test.csv"
    assert tracker_main(["run", str(ds), "--detections", str(rep.csv), "--preset", PRESET, "--out", str(tracked),
                         "-q"]) == 0
    return ds, rep.csv, tracked


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    root = tmp_path_factory.mktemp("newer")
    tiny, other = _make(root, "Tiny", 3), _make(root, "Tiny2", 5)
    # the premise: the same image ids, camera paths decimetres apart
    cams = [read_scene_camera(ds / "test" / "000000" / "scene_camera.json") for ds, _, _ in (tiny, other)]
    assert sorted(cams[0]) == sorted(cams[1])
    centre = lambda c: -c.T_cw[:3, :3].T @ c.T_cw[:3, 3]  # noqa: E731
    assert min(np.linalg.norm(centre(cams[0][i]) - centre(cams[1][i])) for i in cams[0]) > 2 * CAMERA_PATH_TOL_M
    return tiny, other


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# --- estimate: template files --------------------------------------------------------------------------------


def _npz(path: Path, models: Path | None = None) -> Path:
    """A template-set file with a valid header (for the models of ``models``) and a large ``desc`` member."""
    from poseestimate.templates import TEMPLATE_FORMAT, TEMPLATE_VERSION, TemplateSettings, fingerprint

    settings = TemplateSettings()
    fp = fingerprint(models, settings) if models is not None else "0" * 64
    meta = json.dumps({"format": TEMPLATE_FORMAT, "version": TEMPLATE_VERSION, "fingerprint": fp,
                       "settings": settings.to_dict()})
    rng = np.random.default_rng(0)
    np.savez_compressed(path, meta=np.array(meta), desc=rng.integers(0, 8, 200000, dtype=np.uint8))
    return path


@pytest.mark.parametrize("damage", ["truncated", "corrupt inside"])
def test_estimate_run_refuses_a_damaged_template_file_naming_it(two, tmp_path, capsys, damage):
    (ds, _, _), _ = two
    path = _npz(tmp_path / "tpl.npz", ds / "models")
    raw = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    else:  # a flipped run of bytes inside the compressed member: a CRC or deflate error on reading
        mid = len(raw) // 2
        path.write_bytes(raw[:mid] + bytes(b ^ 0xFF for b in raw[mid:mid + 64]) + raw[mid + 64:])
    out = tmp_path / "est"
    assert estimate_main(["run", str(ds), "--out", str(out), "--templates", str(path), "-q"]) == 2
    line = _one_line(_err(capsys))
    assert str(path) in line and "not a readable template set" in line
    assert not out.exists() or not any(out.iterdir())
    assert path.stat().st_size in (len(raw) // 2, len(raw))  # the user's file is never replaced


def test_a_damaged_entry_of_the_template_cache_is_rebuilt(two, tmp_path, monkeypatch, capsys):
    """The cache is the project's own: an unreadable entry (a crash while it was written elsewhere, a full disk)
    is rebuilt, as a missing one is, and said so."""
    from poseestimate.dataset import resolve_templates
    from poseestimate.templates import TemplateSettings, default_cache_path, fingerprint, load_templates

    (ds, _, _), _ = two
    models = tmp_path / "models"
    models.mkdir()
    for name in ("obj_000009.ply", "obj_000009.png"):
        shutil.copy(ds / "models" / name, models / name)
    from posebop.models import read_models_info, write_models_info

    write_models_info(models / "models_info.json", {9: read_models_info(ds / "models" / "models_info.json")[9]})
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    settings = TemplateSettings(views=4)
    entry = default_cache_path(fingerprint(models, settings))
    entry.parent.mkdir(parents=True)
    entry.write_bytes(_npz(tmp_path / "x.npz").read_bytes()[:100])
    assert resolve_templates(models, None, settings=settings) == entry
    err = capsys.readouterr().err
    assert str(entry) in err and "rebuilding this template cache entry" in err
    assert load_templates(entry).obj_ids.tolist() == [9]


# --- synth view / stats, tracker view: output paths ------------------------------------------------------------


@pytest.mark.parametrize("cli", ["synth", "tracker"])
def test_view_out_in_missing_folders_creates_them(two, tmp_path, capsys, cli):
    (ds, csv, _), _ = two
    out = tmp_path / "missing" / "sub" / "x.rrd"
    if cli == "synth":
        code = synth_main(["view", str(ds), "--scene", "0", "--out", str(out), "-q"])
    else:
        code = tracker_main(["view", str(ds), "--scene", "0", "--estimates", str(csv), "--out", str(out), "-q"])
    assert code == 0, _err(capsys)
    assert out.is_file() and [p.name for p in out.parent.iterdir()] == ["x.rrd"]


def test_synth_stats_out_that_is_a_folder_is_refused_before_anything_is_printed(two, tmp_path, capsys):
    (ds, _, _), _ = two
    folder = tmp_path / "existing"
    folder.mkdir()
    assert synth_main(["stats", str(ds), "--out", str(folder)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "Traceback" not in captured.err
    line = _one_line(captured.err)
    assert "--out" in line and str(folder) in line and "is a folder" in line
    assert not any(folder.iterdir()) and not list(tmp_path.glob("*.tmp"))


# --- inputs of another dataset ------------------------------------------------------------------------------------


def test_tracker_view_refuses_the_tracker_states_of_a_run_on_another_dataset(two, tmp_path, capsys):
    (ds, _, _), (_, _, tracked_other) = two
    h5 = tracked_other.with_suffix(".h5")
    out = tmp_path / "v.rrd"
    assert tracker_main(["view", str(ds), "--scene", "0", "--h5", str(h5), "--out", str(out)]) == 2
    line = _one_line(_err(capsys))
    assert str(h5) in line and "camera positions" in line and "another dataset" in line
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("cli", ["viz", "view"])
def test_tracker_viz_and_view_refuse_the_estimates_of_another_dataset(two, tmp_path, capsys, cli):
    """Its sidecar records another camera path at the same image ids."""
    (ds, _, _), (_, csv_other, _) = two
    out = tmp_path / ("overlays" if cli == "viz" else "v.rrd")
    assert tracker_main([cli, str(ds), "--scene", "0", "--estimates", str(csv_other), "--out", str(out)]) == 2
    line = _one_line(_err(capsys))
    assert str(sidecar_path(csv_other)) in line and "another dataset" in line
    assert not out.exists()


def test_tracker_viz_refuses_estimates_of_images_the_scene_lacks(two, tmp_path, capsys):
    (ds, csv, _), _ = two
    header, first, *_ = csv.read_text().splitlines()
    cols = first.split(",")
    cols[1] = "77"  # an image id scene 0 does not have
    bad = tmp_path / "x" / "m_Tiny-test.csv"
    bad.parent.mkdir()
    bad.write_text("\n".join([header, first, ",".join(cols)]) + "\n")
    out = tmp_path / "overlays"
    assert tracker_main(["viz", str(ds), "--scene", "0", "--estimates", str(bad), "--out", str(out)]) == 2
    line = _one_line(_err(capsys))
    assert str(bad) in line and "line 3" in line and "another dataset" in line
    assert not out.exists()


def _with_foreign_sidecar(tiny, other, tmp_path: Path) -> Path:
    """This dataset's estimates (rows repeated to the other sidecar's length) beside the other dataset's sidecar."""
    (_, csv, _), (_, csv_other, _) = tiny, other
    side = read_sidecar(sidecar_path(csv_other))
    header, *rows = csv.read_text().splitlines()
    rows = (rows * (side.rows // len(rows) + 1))[: side.rows]
    path = tmp_path / "mixed" / csv.name
    path.parent.mkdir()
    path.write_text("\n".join([header, *rows]) + "\n")
    shutil.copy(sidecar_path(csv_other), sidecar_path(path))
    return path


@pytest.mark.parametrize("cmd", ["run", "fit-covariance"])
def test_a_sidecar_of_another_dataset_beside_a_csv_of_the_same_length_is_refused(two, tmp_path, capsys, cmd):
    tiny, other = two
    csv = _with_foreign_sidecar(tiny, other, tmp_path)
    out = tmp_path / "out" / ("t_Tiny-test.csv" if cmd == "run" else "cov.yaml")
    args = ["run", str(tiny[0]), "--detections", str(csv), "--preset", PRESET, "--out", str(out)] if cmd == "run" \
        else ["fit-covariance", str(tiny[0]), str(csv), "--out", str(out)]
    assert tracker_main(args) == 2
    line = _one_line(_err(capsys))
    assert str(sidecar_path(csv)) in line and "camera positions" in line
    assert "written by synth measure for dataset Tiny2" in line
    assert not out.parent.exists() or not any(out.parent.iterdir())


# --- rows that are skipped are counted; an empty metric list ----------------------------------------------------


def test_tracker_view_says_how_many_rows_it_skipped_and_why(two, tmp_path, capsys, caplog):
    (ds, csv, _), _ = two
    header, *rows = csv.read_text().splitlines()
    for k in (0, 2):  # a NaN and an infinite translation
        cols = rows[k].split(",")
        cols[5] = ("nan" if k == 0 else "inf") + " 0 500"
        rows[k] = ",".join(cols)
    bad = tmp_path / "x" / csv.name
    bad.parent.mkdir()
    bad.write_text("\n".join([header, *rows]) + "\n")  # no sidecar
    out = tmp_path / "v.rrd"
    assert tracker_main(["view", str(ds), "--scene", "0", "--estimates", str(bad), "--out", str(out), "-q"]) == 0
    err = _err(capsys) + caplog.text  # a logged warning (stderr outside pytest)
    assert f"{bad}: skipped 2 of {len(rows)} rows:" in err and "(lines 2, 4)" in err
    assert out.is_file()


@pytest.mark.parametrize("metrics", ["", " , "])
def test_eval_with_no_metric_is_refused(two, tmp_path, capsys, metrics):
    (ds, csv, _), _ = two
    out = tmp_path / "r.json"
    assert poseeval_main(["eval", str(ds), str(csv), "--metrics", metrics, "--out", str(out)]) == 2
    line = _one_line(_err(capsys))
    assert "--metrics" in line and "vsd" in line
    assert not out.exists()


def test_npz_damage_of_the_cases_above_is_what_numpy_reports_as_a_bad_zip(tmp_path):
    """The truncated file of the first case is not a zip for numpy (no central directory): the case is real."""
    path = _npz(tmp_path / "t.npz")
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(zipfile.BadZipFile):
        np.load(path)
