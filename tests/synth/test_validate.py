"""``synth validate``: valid datasets pass; blank depth, swapped camera poses and wrong object poses are named."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from posebop.images import read_depth, write_png
from posebop.layout import DatasetLayout
from posebop.scene import read_scene_camera, read_scene_gt, write_scene_camera, write_scene_gt
from synth.cli import main as synth_main
from synth.generate import generate_dataset
from synth.validate import JUMP_FLOOR_M, pose_track_jumps, validate_dataset
from tests.synth.conftest import tiny_config


@pytest.fixture(scope="module")
def slow_fps_dataset(tmp_path_factory) -> Path:
    """Static objects, 8 frames at 3 fps: the camera turns ~10 deg between images."""
    out = tmp_path_factory.mktemp("slowfps") / "Slow"
    generate_dataset(tiny_config("scene.frames=8", "scene.fps=3", "scene.objects.count=[2, 2]",
                                 "scene.camera.trajectory.angular_speed_deg=60"), out, progress=False)
    return out


def _copy(src: Path, dst: Path) -> DatasetLayout:
    shutil.copytree(src, dst)
    return DatasetLayout(dst)


def _swap_camera_poses(lay: DatasetLayout, a: int, b: int) -> None:
    cams = read_scene_camera(lay.scene_file(0, "scene_camera.json"))
    cams[a], cams[b] = (type(cams[a])(cams[a].K, cams[a].depth_scale, cams[b].T_cw),
                        type(cams[b])(cams[b].K, cams[b].depth_scale, cams[a].T_cw))
    write_scene_camera(lay.scene_file(0, "scene_camera.json"), cams)


@pytest.mark.parametrize("fixture", ["tiny_dataset", "tiny_dynamic_dataset", "slow_fps_dataset"])
def test_valid_static_and_dynamic_datasets_pass(fixture, request):
    report = validate_dataset(request.getfixturevalue(fixture))
    assert report.ok, str(report)
    assert report.instances > 0


def test_an_all_zero_depth_image_under_visible_objects_is_named(tiny_dataset, tmp_path):
    lay = _copy(tiny_dataset, tmp_path / "d")
    depth = read_depth(lay.depth(0, 1), 0.1)
    write_png(lay.depth(0, 1), np.zeros(depth.shape, np.uint16))
    report = validate_dataset(lay.root)
    text = str(report)
    assert not report.ok
    assert "scene 0 image 1 gt 0" in text and "mask_visib pixels have no depth" in text
    assert "image 0 " not in text and "image 2 " not in text
    assert synth_main(["validate", str(lay.root), "--quiet"]) == 1


def test_a_wrong_px_count_valid_is_named(tiny_dataset, tmp_path):
    lay = _copy(tiny_dataset, tmp_path / "d")
    path = lay.scene_file(0, "scene_gt_info.json")
    info = json.loads(path.read_text())
    info["2"][1]["px_count_valid"] += 7
    path.write_text(json.dumps(info))
    assert "scene 0 image 2 gt 1 (obj" in str(validate_dataset(lay.root))
    assert "px_count_valid" in str(validate_dataset(lay.root))


@pytest.mark.parametrize("fixture", ["tiny_dataset", "tiny_dynamic_dataset"])
def test_swapped_camera_poses_disagree_with_scene_extra(fixture, request, tmp_path):
    lay = _copy(request.getfixturevalue(fixture), tmp_path / "d")
    _swap_camera_poses(lay, 0, 2)
    text = str(validate_dataset(lay.root))
    assert "scene 0 images 0, 2: cam_R/t_w2c differ from T_wc in scene_extra.h5" in text


def test_swapped_camera_poses_without_scene_extra_show_as_world_pose_jumps(slow_fps_dataset, tmp_path):
    lay = _copy(slow_fps_dataset, tmp_path / "d")
    _swap_camera_poses(lay, 2, 5)
    lay.scene_h5(0).unlink()
    report = validate_dataset(lay.root)
    assert "scene 0 images 2, 5: object world poses" in str(report) and "jump by" in str(report)
    assert len(report.problems) == 1, str(report)


def test_an_object_pose_off_its_mask_is_named_on_images_the_geometry_check_skips(tiny_dataset, tmp_path):
    lay = _copy(tiny_dataset, tmp_path / "d")
    gt = read_scene_gt(lay.scene_file(0, "scene_gt.json"))
    T = gt[1][0].T_co.copy()
    T[:3, 3] += [0.08, 0.0, 0.0]
    gt[1][0] = type(gt[1][0])(gt[1][0].obj_id, T)
    write_scene_gt(lay.scene_file(0, "scene_gt.json"), gt)
    text = str(validate_dataset(lay.root, every=2))  # images 0 and 2 get the full geometry check
    assert "scene 0 image 1 gt 0" in text and "outside its mask" in text


def test_pose_track_jumps_accepts_smooth_and_kinked_paths_and_flags_a_displaced_frame():
    t = np.arange(60) / 30.0
    smooth = np.stack([0.2 * np.sin(t), 0.1 * np.cos(2 * t), 0.5 + 0.05 * t], axis=1)
    assert not pose_track_jumps(smooth).any()
    kinked = np.zeros((60, 3))  # at rest, then 3 m/s at once (a DMP segment starting with a random velocity)
    kinked[30:, 0] = 0.1 * np.arange(30)
    assert not pose_track_jumps(kinked).any()
    static = np.tile([0.1, 0.0, 0.05], (60, 1))
    assert not pose_track_jumps(static).any()
    for path in (smooth, kinked, static):
        # a displacement beyond the floor plus a few of the path's own steps
        size = JUMP_FLOOR_M + 0.005 + 4 * np.linalg.norm(np.diff(path, axis=0), axis=1).max()
        for k in (0, 17, 30, 59):
            bad = path.copy()
            bad[k] += [0.0, size, 0.0]
            jumps = pose_track_jumps(bad)
            assert jumps[k] == pytest.approx(size, rel=0.5)
            assert np.count_nonzero(jumps) == 1
    assert not pose_track_jumps(static[:2] + [0.0, 0.5, 0.0]).any()  # two frames: nothing to compare


def test_an_object_pose_that_disagrees_with_scene_extra_is_named(tiny_dynamic_dataset, tmp_path):
    lay = _copy(tiny_dynamic_dataset, tmp_path / "d")
    gt = read_scene_gt(lay.scene_file(0, "scene_gt.json"))
    T = gt[1][2].T_co.copy()
    T[:3, 3] += [0.0, 0.004, 0.0]  # 4 mm: below what the masks and the depth can tell
    gt[1][2] = type(gt[1][2])(gt[1][2].obj_id, T)
    write_scene_gt(lay.scene_file(0, "scene_gt.json"), gt)
    text = str(validate_dataset(lay.root))
    assert "scene 0 images 1: object world poses implied by scene_gt and scene_camera differ from T_wo" in text


def test_invisible_instances_get_no_boxes_and_validate_checks_both_boxes(tiny_dynamic_dataset, tmp_path):
    """bop_toolkit's calc_gt_info.py writes bbox_obj [-1, -1, -1, -1] when nothing of the instance is visible."""
    lay = _copy(tiny_dynamic_dataset, tmp_path / "d")
    path = lay.scene_file(0, "scene_gt_info.json")
    info = json.loads(path.read_text())
    hidden = [(im, g) for im, rows in info.items() for g, r in enumerate(rows) if r["px_count_visib"] == 0]
    assert hidden  # the occluder hides an instance entirely: the case under test
    for im, g in hidden:
        assert info[im][g]["bbox_obj"] == info[im][g]["bbox_visib"] == [-1, -1, -1, -1]
        assert info[im][g]["px_count_all"] > 0  # its silhouette is in view, behind the occluder
    im, g = hidden[0]
    info[im][g]["bbox_obj"] = [10, 10, 5, 5]  # what the project wrote before
    shown = next((i, k) for i, rows in info.items() for k, r in enumerate(rows) if r["px_count_visib"] > 0)
    info[shown[0]][shown[1]]["bbox_visib"][2] += 3
    path.write_text(json.dumps(info))
    text = str(validate_dataset(lay.root, geometry=False))
    assert f"image {im} gt {g} (obj" in text and "bbox_obj [10, 10, 5, 5] for an instance with no visible" in text
    assert f"image {shown[0]} gt {shown[1]} (obj" in text and "but mask_visib's box is" in text
