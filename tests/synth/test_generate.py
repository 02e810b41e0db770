"""Dataset generation: determinism, resume, atomic scenes, validation, bad input."""

import filecmp
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from posebop.layout import DatasetLayout
from posebop.models import model_path, read_ply
from posebop.scene import read_scene_gt, write_scene_gt
from poserender.placement import _obb, obb_overlap
from synth.cli import main as synth_main
from synth.generate import generate_dataset
from synth.validate import validate_dataset
from tests.synth.conftest import tiny_config


def _files(root: Path, patterns=("*.json", "*.png")) -> list[Path]:
    return sorted(p.relative_to(root) for pat in patterns for p in root.rglob(pat))


def test_same_seed_gives_byte_identical_json_and_png(tiny_dataset, tmp_path):
    again = tmp_path / "again"
    generate_dataset(tiny_config(), again, progress=False)
    files = _files(tiny_dataset)
    assert files == _files(again) and len(files) > 20
    _, mismatch, errors = filecmp.cmpfiles(tiny_dataset, again, [str(f) for f in files], shallow=False)
    assert mismatch == [] and errors == []


def test_different_seed_gives_a_different_scene(tiny_dataset, tmp_path):
    other = tmp_path / "other"
    generate_dataset(tiny_config("seed=4"), other, progress=False)
    a = (tiny_dataset / "test/000000/scene_gt.json").read_bytes()
    assert a != (other / "test/000000/scene_gt.json").read_bytes()


def test_static_objects_rest_on_the_table_without_interpenetration(tiny_dataset):
    import h5py

    with h5py.File(DatasetLayout(tiny_dataset).scene_h5(0)) as f:
        T_wo = f["T_wo"][0]
        obj_ids = f["obj_ids"][:]
    boxes = []
    for T, obj_id in zip(T_wo, obj_ids, strict=True):
        v = read_ply(model_path(tiny_dataset / "models", int(obj_id))).vertices @ T[:3, :3].T + T[:3, 3]
        assert v[:, 2].min() == pytest.approx(0.0, abs=1e-6)  # resting on the table top
        boxes.append(_obb(v))
    # footprints (boxes containing each object's xy convex hull) are disjoint, so the solids are too
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not obb_overlap(boxes[i], boxes[j])


def test_generated_dataset_validates(tiny_dataset):
    report = validate_dataset(tiny_dataset)
    assert report.ok, str(report)
    assert report.instances == 12


def test_validate_catches_a_missing_mask_and_a_wrong_pose(tiny_dataset, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(tiny_dataset, broken)
    lay = DatasetLayout(broken)
    os.remove(lay.mask(0, 1, 2))
    gt = read_scene_gt(lay.scene_file(0, "scene_gt.json"))
    T = gt[2][0].T_co.copy()
    T[:3, 3] += [0.03, 0.0, 0.0]
    gt[2][0] = type(gt[2][0])(gt[2][0].obj_id, T)
    write_scene_gt(lay.scene_file(0, "scene_gt.json"), gt)
    report = validate_dataset(broken)
    text = str(report)
    assert not report.ok
    assert "000001_000002.png: image is missing" in text
    assert "scene 0 image 2 gt 0" in text
    assert synth_main(["validate", str(broken)]) == 1


def test_finished_scene_is_skipped_and_unfinished_one_never_appears(tiny_dataset, tmp_path):
    out = tmp_path / "resume"
    shutil.copytree(tiny_dataset, out)
    stale = out / "test" / ".tmp-000001-999"
    stale.mkdir()
    (stale / "junk").write_text("left by a killed run")
    before = (out / "test/000000/scene_gt.json").stat().st_mtime_ns
    report = generate_dataset(tiny_config("scenes=2"), out, progress=False)
    assert report.skipped == [0] and report.generated == [1]
    assert (out / "test/000000/scene_gt.json").stat().st_mtime_ns == before
    assert sorted(p.name for p in (out / "test").iterdir()) == ["000000", "000001"]


def test_a_failing_scene_leaves_no_folder_under_its_final_name(tmp_path, monkeypatch):
    import synth.generate as gen

    def boom(*args, **kwargs):
        raise RuntimeError("simulated crash while rendering")

    monkeypatch.setattr(gen, "render_scene", boom)
    with pytest.raises(RuntimeError):
        generate_dataset(tiny_config(), tmp_path / "crash", progress=False)
    assert list((tmp_path / "crash" / "test").iterdir()) == []


@pytest.mark.parametrize("yaml_text, key", [
    ("scene:\n  frame: 3\n", "scene.frame"),
    ("scene:\n  camera:\n    trajectory:\n      radius: -2\n", "scene.camera.trajectory.radius"),
    ("scene:\n  render:\n    shadows: maybe\n", "scene.render.shadows"),
    ("scene:\n  objects:\n    ids: [1, NoSuchThing]\n", "NoSuchThing"),
])
def test_bad_yaml_names_file_and_key_exits_2_and_writes_nothing(tmp_path, capsys, yaml_text, key):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    out = tmp_path / "out"
    assert synth_main(["generate", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and key in err
    assert not out.exists()


def test_cli_generate_with_overrides(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("name: Cli\nscene:\n  objects:\n    ids: [Milk, 3]\n    count: [2, 2]\n")
    out = tmp_path / "cli"
    args = ["generate", str(cfg), "--out", str(out), "--frames", "2", "--num-scenes", "1", "--quiet",
            "--set", "scene.camera.intrinsics={width: 96, height: 72, fx: 92.1, fy: 92.1, cx: 48.9, cy: 35.8}"]
    assert synth_main(args) == 0
    gt = read_scene_gt(out / "test/000000/scene_gt.json")
    assert len(gt) == 2 and {g.obj_id for g in gt[0]} <= {14, 3}
    assert np.asarray(read_scene_gt(out / "test/000000/scene_gt.json")[0][0].T_co).shape == (4, 4)


def test_object_depth_beyond_the_uint16_range_fails_the_scene_instead_of_writing_clipped_depth(tmp_path, capsys):
    from synth.motion.camera_paths import look_at

    # a camera file skips the config-time depth bound: the render-time check must catch it
    np.savez(tmp_path / "far.npz", T_wc=look_at(np.array([3.0, 0.0, 1.0]), np.zeros(3))[None])
    cfg = tmp_path / "far.yaml"
    cfg.write_text(f"scene:\n  camera:\n    trajectory: {{kind: file, file: {tmp_path / 'far.npz'}}}\n"
                   "  render: {depth_scale: 0.03}\n")
    args = ["generate", str(cfg), "--out", str(tmp_path / "out"), "--quiet", "--frames", "1", "--set",
            "scene.camera.intrinsics={width: 160, height: 120, fx: 153.55, fy: 153.55, cx: 81.44, cy: 59.59}",
            "--set", "scene.objects.count=[3, 3]", "--num-scenes", "1"]
    assert synth_main(args) == 2
    err = capsys.readouterr().err
    assert "scene 0 frame 0:" in err and "raise scene.render.depth_scale" in err and "\n" not in err.strip()
    assert [p.name for p in (tmp_path / "out" / "test").iterdir()] == []


def test_a_random_background_does_not_enter_the_object_masks(tmp_path):
    from posebop.images import read_mask, read_rgb

    # a low camera sees the sky behind the objects
    view = "scene.camera.trajectory={elevation_deg: [6, 6], radius: 0.4, angular_speed_deg: 0}"
    plain, sky = tmp_path / "plain", tmp_path / "sky"
    generate_dataset(tiny_config("scene.frames=1", view), plain, progress=False)
    generate_dataset(tiny_config("scene.frames=1", view, "scene.textures.randomize_background=true"), sky,
                     progress=False)
    lay_plain, lay_sky = DatasetLayout(plain), DatasetLayout(sky)
    assert not np.array_equal(read_rgb(lay_plain.rgb(0, 0)), read_rgb(lay_sky.rgb(0, 0)))
    for gt_id in range(4):
        for path in ("mask", "mask_visib"):
            a = read_mask(getattr(lay_plain, path)(0, 0, gt_id))
            b = read_mask(getattr(lay_sky, path)(0, 0, gt_id))
            assert np.array_equal(a, b), (path, gt_id)
    assert validate_dataset(sky).ok



def test_one_and_two_workers_give_identical_files(tiny_dataset, tmp_path):
    two = tmp_path / "two"
    generate_dataset(tiny_config("scenes=2"), two, workers=2, progress=False)
    one = tmp_path / "one"
    shutil.copytree(tiny_dataset, one)  # scene 0 by one process, scene 1 resumed by another
    generate_dataset(tiny_config("scenes=2"), one, workers=1, progress=False)
    files = _files(two, ("*.json", "*.png"))
    assert files == _files(one, ("*.json", "*.png")) and len(files) > 40
    _, mismatch, errors = filecmp.cmpfiles(one, two, [str(f) for f in files], shallow=False)
    assert mismatch == [] and errors == []
