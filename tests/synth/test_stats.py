"""``synth stats``: motion statistics against a hand computation from the raw scene_extra.h5 arrays."""

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from posebop.errors import BopFormatError
from posecore.errors import ConfigError
from synth.cli import main as synth_main
from synth.generate import generate_dataset
from synth.stats import PAPER_REFERENCE, STATISTICS, motion_stats
from tests.synth.conftest import tiny_config


@pytest.fixture(scope="module")
def dynamic_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stats") / "TinyDynamic"
    cfg = tiny_config("scenes=2", "scene.frames=8", "scene.objects.count=[2, 2]", "scene.objects.motion=dmp")
    generate_dataset(cfg, out, progress=False)
    return out


def _hand_samples(h5_path: Path) -> dict[str, list[float]]:
    """The statistics' samples written out frame by frame from their definitions (constant frame rate)."""
    with h5py.File(h5_path) as f:
        t, T_wc, T_wo = f["timestamps"][:], f["T_wc"][:], f["T_wo"][:]
    dt = t[1] - t[0]
    assert np.allclose(np.diff(t), dt)  # the second differences below assume it
    out: dict[str, list[float]] = {name: [] for name in STATISTICS}

    def rotvec_step(R_a, R_b):
        return (Rotation.from_matrix(R_a).inv() * Rotation.from_matrix(R_b)).as_rotvec()

    def add(prefix: str, T: np.ndarray) -> None:
        p, R = T[:, :3, 3], T[:, :3, :3]
        for k in range(len(T) - 1):
            out[f"{prefix}_linear_speed" if prefix == "object" else "camera_centre_speed"].append(
                np.linalg.norm(p[k + 1] - p[k]) / dt)
            out[f"{prefix}_angular_speed"].append(np.linalg.norm(rotvec_step(R[k], R[k + 1])) / dt)
        for k in range(1, len(T) - 1):
            out[f"{prefix}_linear_acceleration"].append(np.linalg.norm(p[k + 1] - 2 * p[k] + p[k - 1]) / dt**2)
            if prefix == "object":
                out["object_angular_acceleration"].append(
                    np.linalg.norm(rotvec_step(R[k], R[k + 1]) - rotvec_step(R[k - 1], R[k])) / dt**2)

    for i in range(T_wo.shape[1]):
        add("object", T_wo[:, i])
    add("camera", T_wc)
    for k in range(len(T_wc) - 1):
        cos = np.dot(T_wc[k, :3, 2], T_wc[k + 1, :3, 2])
        out["camera_view_change"].append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return out


def _assert_summary(ours: dict, values: list[float]) -> None:
    v = np.asarray(values)
    assert ours["n"] == len(v)
    # arccos in the hand computation resolves angles to ~1e-8 rad only, hence the absolute tolerance
    expected = {"median": np.median(v), "rms": np.sqrt(np.mean(v**2)), "p90": np.percentile(v, 90), "max": v.max()}
    for key, value in expected.items():
        assert ours[key] == pytest.approx(value, rel=1e-9, abs=1e-6), key


def test_every_statistic_matches_a_hand_computation_per_scene_and_pooled(dynamic_dataset):
    stats = motion_stats(dynamic_dataset)
    hand = {sid: _hand_samples(dynamic_dataset / "test" / f"{sid:06d}" / "scene_extra.h5") for sid in (0, 1)}
    assert stats["scenes"] == [0, 1] and stats["frames"] == 16 and stats["objects"] == 4
    for name in STATISTICS:
        for sid in (0, 1):
            _assert_summary(stats["per_scene"][str(sid)][name], hand[sid][name])
        _assert_summary(stats["pooled"][name], hand[0][name] + hand[1][name])
    assert stats["pooled"]["object_linear_speed"]["n"] == 2 * 2 * 7
    assert stats["pooled"]["object_angular_acceleration"]["n"] == 2 * 2 * 6
    assert stats["pooled"]["object_linear_speed"]["median"] > 0.01  # the DMP objects do move
    # moving objects: the dynamic reference, and ratio = ours / paper for each of its numbers
    assert stats["reference_set"] == "dynamic" and stats["reference"] == PAPER_REFERENCE["dynamic"]
    for name, ref in PAPER_REFERENCE["dynamic"].items():
        for key, value in ref.items():
            assert stats["ratio"][name][key] == pytest.approx(stats["pooled"][name][key] / value)


def test_speeds_use_the_files_time_stamps(dynamic_dataset, tmp_path):
    copy = tmp_path / "slow"
    (copy / "test" / "000000").mkdir(parents=True)
    shutil.copy(dynamic_dataset / "camera.json", copy / "camera.json")
    h5_copy = copy / "test" / "000000" / "scene_extra.h5"
    shutil.copy(dynamic_dataset / "test" / "000000" / "scene_extra.h5", h5_copy)
    with h5py.File(h5_copy, "r+") as f:
        f["timestamps"][...] = 2.0 * f["timestamps"][:]  # the same poses at 15 fps
    fast = motion_stats(dynamic_dataset, scenes=[0])["pooled"]
    slow = motion_stats(copy)["pooled"]
    for name, factor in (("object_linear_speed", 0.5), ("camera_angular_speed", 0.5),
                         ("object_linear_acceleration", 0.25), ("camera_view_change", 1.0)):
        assert slow[name]["median"] == pytest.approx(factor * fast[name]["median"], rel=1e-9)


def test_uneven_time_steps_give_the_true_rates_of_a_constant_acceleration_and_spin(dynamic_dataset, tmp_path):
    """p = a t^2 / 2 and R = Exp(w t) sampled at uneven times: speed a t at mid-step, acceleration |a|, spin |w|."""
    t = np.cumsum([0.0, 0.03, 0.05, 0.02, 0.04, 0.03])
    a, w = np.array([0.3, -0.4, 1.2]), np.array([0.5, 0.2, -0.1])
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(t[:, None] * w).as_matrix()
    T[:, :3, 3] = 0.5 * t[:, None] ** 2 * a
    scene = tmp_path / "ds" / "test" / "000000"
    scene.mkdir(parents=True)
    shutil.copy(dynamic_dataset / "camera.json", tmp_path / "ds" / "camera.json")
    with h5py.File(scene / "scene_extra.h5", "w") as f:
        f["timestamps"], f["T_wc"], f["T_wo"] = t, T, T[:, None]
    pooled = motion_stats(tmp_path / "ds")["pooled"]
    mid_speeds = np.linalg.norm(a) * 0.5 * (t[1:] + t[:-1])
    for prefix in ("object_linear", "camera_centre"):
        assert pooled[f"{prefix}_speed"]["max"] == pytest.approx(mid_speeds.max(), rel=1e-9)
        assert pooled[f"{prefix}_speed"]["median"] == pytest.approx(np.median(mid_speeds), rel=1e-9)
    for name in ("object_linear_acceleration", "camera_linear_acceleration"):
        assert pooled[name]["median"] == pytest.approx(np.linalg.norm(a), rel=1e-9)
        assert pooled[name]["max"] == pytest.approx(np.linalg.norm(a), rel=1e-9)
    for name in ("object_angular_speed", "camera_angular_speed"):
        assert pooled[name]["max"] == pytest.approx(np.linalg.norm(w), rel=1e-9)
    assert pooled["object_angular_acceleration"]["max"] < 1e-9


def test_static_dataset_objects_do_not_move_and_get_the_static_reference(tiny_dataset):
    stats = motion_stats(tiny_dataset)
    for name in ("object_linear_speed", "object_angular_speed", "object_linear_acceleration",
                 "object_angular_acceleration"):
        assert stats["pooled"][name]["n"] > 0
        assert stats["pooled"][name]["max"] < 1e-12
    assert stats["pooled"]["camera_centre_speed"]["median"] > 0.01  # the camera still walks
    assert stats["reference_set"] == "static" and set(stats["ratio"]) == set(PAPER_REFERENCE["static"])
    assert motion_stats(tiny_dataset, reference="dynamic")["reference_set"] == "dynamic"
    none = motion_stats(tiny_dataset, reference="none")
    assert none["reference_set"] is None and none["reference"] == {} and none["ratio"] == {}


def test_cli_prints_the_table_and_writes_the_library_result_as_json(dynamic_dataset, tmp_path, capsys):
    out = tmp_path / "sub" / "stats.json"
    assert synth_main(["stats", str(dynamic_dataset), "--scenes", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "object linear speed" in printed and "0.063 / 0.149 / 0.25" in printed
    assert json.loads(out.read_text()) == motion_stats(dynamic_dataset, "test", [1])
    assert [p.name for p in out.parent.iterdir()] == ["stats.json"]  # no temporary file left


def test_bad_input_is_one_line_naming_the_file(dynamic_dataset, tmp_path, capsys):
    assert synth_main(["stats", str(dynamic_dataset), "--scenes", "0,5"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(dynamic_dataset / "test") in err and "[5]" in err
    with pytest.raises(ConfigError, match="not a BOP dataset"):
        motion_stats(tmp_path)
    scene = tmp_path / "ds" / "test" / "000000"
    scene.mkdir(parents=True)
    shutil.copy(dynamic_dataset / "camera.json", tmp_path / "ds" / "camera.json")
    with pytest.raises(ConfigError, match=f"{scene / 'scene_extra.h5'}: missing"):
        motion_stats(tmp_path / "ds")
    with h5py.File(scene / "scene_extra.h5", "w") as f:
        f["timestamps"] = np.arange(3) / 30.0
        f["T_wc"] = np.tile(np.eye(4), (3, 1, 1))
    with pytest.raises(BopFormatError, match="scene_extra.h5: no 'T_wo' dataset"):
        motion_stats(tmp_path / "ds")
