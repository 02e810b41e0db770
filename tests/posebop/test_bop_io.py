"""The BOP format layer: round trips, bop_toolkit's conventions and clear errors."""

import json

import numpy as np
import pytest

from posebop.errors import BopFormatError
from posebop.models import ModelInfo, read_models_info, symmetry_transformations, write_models_info
from posebop.poses import pose_from_bop, pose_to_bop
from posebop.results import Estimate, parse_results_name, read_results, write_results
from posebop.scene import (
    CameraFrame,
    GtInfo,
    GtPose,
    read_scene_camera,
    read_scene_gt,
    read_scene_gt_info,
    targets_from_gt,
    write_scene_camera,
    write_scene_gt,
    write_scene_gt_info,
)


def _pose(seed: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = rng.uniform(-0.3, 0.3, 3) + [0, 0, 0.8]
    return T


def test_poses_are_millimetres_and_row_major_on_disk():
    T = _pose(0)
    R, t = pose_to_bop(T)
    assert np.allclose(np.array(R).reshape(3, 3), T[:3, :3]) and np.allclose(t, T[:3, 3] * 1000)
    assert np.allclose(pose_from_bop(R, t), T)


def test_scene_files_round_trip_exactly(tmp_path):
    gt = {0: [GtPose(3, _pose(1)), GtPose(7, _pose(2))], 1: [GtPose(3, _pose(3))]}
    K = np.array([[600.0, 0, 320.5], [0, 601.0, 240.25], [0, 0, 1]])
    cams = {0: CameraFrame(K, 0.1, _pose(4)), 1: CameraFrame(K, 0.1, None)}
    info = {0: [GtInfo((1, 2, 3, 4), (1, 2, 3, 3), 100, 90, 80, 0.8)] * 2, 1: [GtInfo((-5, 2, 30, 4), (0, 2, 3, 3),
                                                                                  50, 20, 10, 0.2)]}
    write_scene_gt(tmp_path / "scene_gt.json", gt)
    write_scene_camera(tmp_path / "scene_camera.json", cams)
    write_scene_gt_info(tmp_path / "scene_gt_info.json", info)
    back = read_scene_gt(tmp_path / "scene_gt.json")
    assert [g.obj_id for g in back[0]] == [3, 7]
    assert np.allclose(back[0][1].T_co, gt[0][1].T_co, atol=1e-12)
    cb = read_scene_camera(tmp_path / "scene_camera.json")
    assert np.allclose(cb[0].K, K) and np.allclose(cb[0].T_cw, cams[0].T_cw) and cb[1].T_cw is None
    assert read_scene_gt_info(tmp_path / "scene_gt_info.json") == info
    raw = json.loads((tmp_path / "scene_gt.json").read_text())
    assert set(raw["0"][0]) == {"cam_R_m2c", "cam_t_m2c", "obj_id"}
    targets = targets_from_gt(5, gt, info, visib_min=0.5)
    assert [(t.im_id, t.obj_id, t.inst_count) for t in targets] == [(0, 3, 1), (0, 7, 1)]


def test_malformed_scene_file_names_file_and_field(tmp_path):
    (tmp_path / "scene_gt.json").write_text('{"0": [{"cam_R_m2c": [1, 0, 0], "cam_t_m2c": [0, 0, 1], "obj_id": 1}]}')
    with pytest.raises(BopFormatError, match=r"scene_gt.json: image 0, gt 0: 'cam_R_m2c' must be 9 finite"):
        read_scene_gt(tmp_path / "scene_gt.json")
    with pytest.raises(BopFormatError, match="file is missing"):
        read_scene_gt(tmp_path / "nope.json")
    (tmp_path / "scene_camera.json").write_text('{"0": {"cam_K": [1, 0, 0, 0, 1, 0, 0, 0, "a"], "depth_scale": 1}}')
    with pytest.raises(BopFormatError, match=r"scene_camera.json: image 0: 'cam_K' must be 9 finite"):
        read_scene_camera(tmp_path / "scene_camera.json")
    (tmp_path / "scene_camera.json").write_text('{"0": {"cam_K": [1, 0, 0, 0, 1, 0, 0, 0, 1], "depth_scale": "1"}}')
    with pytest.raises(BopFormatError, match=r"scene_camera.json: image 0: 'depth_scale' must be a number"):
        read_scene_camera(tmp_path / "scene_camera.json")


def test_results_csv_round_trip_with_one_time_per_image(tmp_path):
    path = tmp_path / "mine_hope-test.csv"
    rows = [Estimate(0, 1, 3, 0.9, _pose(5), 0.02), Estimate(0, 1, 4, 0.5, _pose(6), 0.07),
            Estimate(0, 2, 3, 0.4, _pose(7), 0.03)]
    assert write_results(path, rows) == 3
    back, report = read_results(path)
    assert report.skipped == 0 and len(back) == 3
    assert [r.time for r in back] == [0.02, 0.02, 0.03]  # bop_toolkit requires one time per image
    assert np.allclose(back[1].T_co, rows[1].T_co, atol=1e-9)
    assert parse_results_name(path) == ("mine", "hope", "test")
    with pytest.raises(BopFormatError):
        parse_results_name(tmp_path / "my_method_hope-test.csv")


def test_bad_result_rows_are_reported_with_line_numbers(tmp_path):
    path = tmp_path / "bad_x-test.csv"
    R = "1 0 0 0 1 0 0 0 1"
    path.write_text("scene_id,im_id,obj_id,score,R,t,time\n"
                    f"0,0,1,0.9,{R},0 0 500,0.1\n"
                    f"0,0,2,0.9,{R},0 0 nan,0.1\n"
                    f"0,0,3,0.9,2 0 0 0 1 0 0 0 1,0 0 500,0.1\n"
                    f"0,0,4,0.9,{R},0 0 500\n"
                    f"0,0,5,0.9,{R},0 0 500,0.2\n")
    rows, report = read_results(path, strict=False)
    assert len(rows) == 1
    assert [n for n, _ in report.problems] == [3, 4, 5, 6]
    assert "NaN" in report.problems[0][1] and "rotation" in report.problems[1][1]
    assert "7 columns" in report.problems[2][1] and "time" in report.problems[3][1]
    with pytest.raises(BopFormatError, match="line 3"):
        read_results(path, strict=True)


def test_continuous_symmetry_is_discretised_into_315_rotations_as_bop_toolkit(tmp_path):
    info = ModelInfo(1, 0.1, np.array([-0.05, -0.05, -0.05]), np.array([0.1, 0.1, 0.1]),
                     symmetries_discrete=(np.diag([-1.0, -1.0, 1.0, 1.0]),),
                     symmetries_continuous=((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
    S = symmetry_transformations(info)
    assert S.shape == (2 * 315, 4, 4)
    assert np.allclose(S[0], np.eye(4))
    write_models_info(tmp_path / "models_info.json", {1: info})
    back = read_models_info(tmp_path / "models_info.json")[1]
    assert back.diameter == pytest.approx(0.1) and len(back.symmetries_discrete) == 1
    assert json.loads((tmp_path / "models_info.json").read_text())["1"]["diameter"] == pytest.approx(100.0)
