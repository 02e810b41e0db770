"""The project's own formats (posebop.formats): each reader gives back what its writer wrote, a rewrite gives
the same bytes, files from before the version field read as version 1, and other versions are refused."""

import json

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from posebop.errors import BopFormatError
from posebop.formats.scene_extra import SceneExtra, read_scene_extra, write_scene_extra
from posebop.formats.sidecar import Sidecar, SidecarFrames, read_sidecar, sidecar_path, write_sidecar
from posebop.formats.tracks import (
    SceneTracks,
    TrackRecord,
    TracksFile,
    TracksWriter,
    iter_scenes,
    literal_or_text,
    read_tracks,
    write_tracks,
)
from posebop.models import ModelInfo, read_models_info, write_models_info


def _poses(rng, *shape) -> np.ndarray:
    T = np.tile(np.eye(4), (*shape, 1, 1))
    T[..., :3, :3] = Rotation.random(int(np.prod(shape)), random_state=rng).as_matrix().reshape(*shape, 3, 3)
    T[..., :3, 3] = rng.normal(size=(*shape, 3))
    return T


def _assert_same(a, b) -> None:
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype and np.array_equal(x, y), name
        else:
            assert x == y, name


# --- sidecar ---------------------------------------------------------------------------------------------------

def _sidecar(rng) -> Sidecar:
    n = 7
    frames = {3: SidecarFrames(np.array([0, 1, 2]), np.array([0.0, 1 / 30, 2 / 30]), _poses(rng, 3)),
              0: SidecarFrames(np.array([5]), np.array([0.5]), _poses(rng, 1))}
    return Sidecar(n_px=rng.uniform(0, 1e4, n), bbox=rng.integers(0, 600, (n, 4)), t=rng.uniform(0, 1, n),
                   frames=frames, csv="m_D-test.csv", sim={"gt_id": list(range(n)), "seed": 4})


def test_sidecar_round_trip_and_same_bytes(tmp_path):
    side = _sidecar(np.random.default_rng(0))
    path = sidecar_path(tmp_path / "m_D-test.csv")
    assert path.name == "m_D-test.sidecar.json"
    write_sidecar(path, side)
    back = read_sidecar(path, n_rows=7)
    for name in ("n_px", "bbox", "t"):
        assert np.array_equal(getattr(back, name), getattr(side, name)), name
    assert back.bbox.dtype.kind == "i" and back.rows == 7 and back.csv == "m_D-test.csv" and back.version == 1
    assert list(back.frames) == [3, 0] and dict(back.sim) == dict(side.sim)
    for sid, fr in side.frames.items():
        _assert_same(back.frames[sid], fr)
    first = path.read_bytes()
    write_sidecar(path, back)
    assert path.read_bytes() == first
    data = json.loads(first)
    assert (data["format"], data["version"], data["rows"]) == ("pose-measurements-sidecar", 1, 7)


def test_sidecar_refuses_other_versions_formats_and_row_counts(tmp_path):
    path = tmp_path / "x.sidecar.json"
    write_sidecar(path, _sidecar(np.random.default_rng(1)))
    data = json.loads(path.read_text())
    with pytest.raises(BopFormatError, match="7 rows in the sidecar but 8 data lines"):
        read_sidecar(path, n_rows=8)
    for change, message in (({"version": 2}, "version 2 is not known"), ({"format": "other"}, "'other' is not"),
                            ({"format": None, "version": None}, "no 'format' and 'version' fields")):
        path.write_text(json.dumps({**data, **change}))
        with pytest.raises(BopFormatError, match=message) as err:
            read_sidecar(path)
        assert str(err.value).startswith(str(path))
    path.write_text(json.dumps({**data, "columns": {**data["columns"], "t": [0.1]}}))
    with pytest.raises(BopFormatError, match="'columns.t' has 1 entries"):
        read_sidecar(path)


# --- scene_extra.h5 ---------------------------------------------------------------------------------------------

def _scene_extra(rng, boxes: bool = True, robot: bool = True) -> SceneExtra:
    n, m, b = 5, 3, 2
    occ = {"occluder_T_wb": _poses(rng, n, b), "occluder_present": rng.uniform(size=(n, b)) > 0.5,
           "occluder_half_size": rng.uniform(0.05, 0.1, (b, 3))} if boxes else {}
    rob = {"robot_joints": rng.normal(size=(n, 7)), "T_flange_cam": _poses(rng, 1)[0],
           "T_flange_cam_measured": _poses(rng, 1)[0]} if robot else {}
    exposure = np.where(rng.uniform(size=n) > 0.5, 0.02, 0.0)
    return SceneExtra(timestamps=np.arange(n) / 30.0, T_wc=_poses(rng, n), T_wo=_poses(rng, n, m),
                      obj_ids=np.array([4, 1, 4]), T_wc_measured=_poses(rng, n), blurred=exposure > 0,
                      exposure_s=exposure, camera_twist=rng.normal(size=(n, 6)),
                      object_twist=rng.normal(size=(n, m, 6)), seed=11, scene_id=2, scene_seed_entropy="1234",
                      config_yaml="name: X\n", **occ, **rob)


@pytest.mark.parametrize("boxes,robot", [(True, True), (False, False)])
def test_scene_extra_round_trip_and_same_bytes(tmp_path, boxes, robot):
    extra = _scene_extra(np.random.default_rng(2), boxes, robot)
    path = tmp_path / "scene_extra.h5"
    write_scene_extra(path, extra)
    back = read_scene_extra(path)
    _assert_same(back, extra)
    assert back.frames == 5 and (back.occluder_T_wb is None) == (not boxes)
    first = path.read_bytes()
    write_scene_extra(path, back)
    assert path.read_bytes() == first
    with h5py.File(path) as f:
        assert f.attrs["format"] == "synth-scene-extra" and f.attrs["version"] == 1
        assert list(f)[:4] == ["timestamps", "obj_ids", "T_wc", "T_wc_measured"]  # the generator's order


def test_scene_extra_without_version_is_version_1_and_other_versions_are_refused(tmp_path):
    path = tmp_path / "scene_extra.h5"
    rng = np.random.default_rng(3)
    with h5py.File(path, "w") as f:  # as written before the version field: datasets and no format attribute
        f["timestamps"], f["T_wc"], f["T_wo"] = np.arange(4) / 30.0, _poses(rng, 4), _poses(rng, 4, 2)
    back = read_scene_extra(path)
    assert back.version == 1 and back.T_wo.shape == (4, 2, 4, 4) and back.obj_ids is None and back.seed is None
    with h5py.File(path, "r+") as f:
        f.attrs["format"], f.attrs["version"] = "synth-scene-extra", 2
    with pytest.raises(BopFormatError, match=r"scene_extra.h5: synth-scene-extra version 2 is not known"):
        read_scene_extra(path)


@pytest.mark.parametrize("key,value,message", [
    ("T_wo", np.zeros((3, 2, 4, 4)), "'T_wo' has shape (3, 2, 4, 4), expected (n, m, 4, 4) with n = 4"),
    ("blurred", np.zeros(5, bool), "'blurred' has shape (5,), expected (n,)"),
    ("object_twist", np.zeros((4, 3, 6)), "'object_twist' has shape (4, 3, 6), expected (n, m, 6)"),
])
def test_scene_extra_shapes_are_checked(tmp_path, key, value, message):
    path = tmp_path / "scene_extra.h5"
    rng = np.random.default_rng(4)
    with h5py.File(path, "w") as f:
        f["timestamps"], f["T_wc"], f["T_wo"] = np.arange(4) / 30.0, _poses(rng, 4), _poses(rng, 4, 2)
        if key in f:
            del f[key]
        f[key] = value
    with pytest.raises(BopFormatError, match=f"^{path}: " + message.replace("(", r"\(").replace(")", r"\)")):
        read_scene_extra(path)


def test_scene_extra_names_a_missing_dataset_and_a_file_that_is_not_hdf5(tmp_path):
    path = tmp_path / "scene_extra.h5"
    with h5py.File(path, "w") as f:
        f["timestamps"] = np.arange(3) / 30.0
    with pytest.raises(BopFormatError, match="scene_extra.h5: no 'T_wc' dataset"):
        read_scene_extra(path)
    path.write_text("not hdf5")
    with pytest.raises(BopFormatError, match="scene_extra.h5: not a readable HDF5 file"):
        read_scene_extra(path)


# --- tracks .h5 -------------------------------------------------------------------------------------------------

def _tracks(rng) -> TracksFile:
    scenes = {}
    for sid, ntracks in ((0, 2), (4, 1)):
        tracks = {}
        for tid in range(ntracks):
            k = 3 + tid
            A = rng.normal(size=(k, 6, 6))
            tracks[tid + 10 * sid] = TrackRecord(
                tid + 10 * sid, 5 + tid, np.arange(k, dtype=np.int64) + tid, np.arange(k) / 30.0, _poses(rng, k),
                A @ A.transpose(0, 2, 1), rng.uniform(size=k) > 0.3, rng.uniform(size=k) > 0.5,
                rng.uniform(size=k) > 0.5, rng.uniform(size=k))
        scenes[sid] = SceneTracks(sid, np.arange(6, dtype=np.int64), _poses(rng, 6), tracks,
                                  {"frames": 6, "detections": 9})
    return TracksFile(scenes, repr({"motion": {"model": "constant_pose"}, "tau": 1e-5}))


def test_tracks_round_trip_and_same_bytes(tmp_path):
    tf = _tracks(np.random.default_rng(5))
    path = tmp_path / "run.h5"
    write_tracks(path, tf)
    back = read_tracks(path)
    assert back.version == 1 and back.config == tf.config and list(back.scenes) == [0, 4]
    assert literal_or_text(back.config) == {"motion": {"model": "constant_pose"}, "tau": 1e-5}
    for sid, scene in tf.scenes.items():
        got = back.scenes[sid]
        assert list(got.tracks) == list(scene.tracks) and dict(got.stats) == dict(scene.stats)
        assert np.array_equal(got.camera_im_id, scene.camera_im_id)
        assert np.array_equal(got.camera_T_wc, scene.camera_T_wc)
        for tid, tr in scene.tracks.items():
            _assert_same(got.tracks[tid], tr)
    first = path.read_bytes()
    write_tracks(path, back)
    assert path.read_bytes() == first
    assert [s.scene_id for s in iter_scenes(path, [4])] == [4]


def test_tracks_without_version_are_version_1_and_other_versions_are_refused(tmp_path):
    path = tmp_path / "run.h5"
    write_tracks(path, _tracks(np.random.default_rng(6)))
    with h5py.File(path, "r+") as f:  # a file from before the version field
        del f.attrs["format"], f.attrs["version"]
    assert read_tracks(path).version == 1 and len(read_tracks(path, [0]).scenes[0].tracks) == 2
    with h5py.File(path, "r+") as f:
        f.attrs["format"], f.attrs["version"] = "pose-tracks", 3
    with pytest.raises(BopFormatError, match=r"run.h5: pose-tracks version 3 is not known .*known: 1"):
        read_tracks(path)
    with h5py.File(path, "r+") as f:
        f.attrs["version"] = 1
        del f["scene_000000/track_000000/cov"]
    with pytest.raises(BopFormatError, match="scene_000000/track_000000: needs obj_id and"):
        read_tracks(path)


def test_tracks_writer_leaves_no_file_when_interrupted(tmp_path):
    path = tmp_path / "run.h5"
    tf = _tracks(np.random.default_rng(7))
    with pytest.raises(RuntimeError), TracksWriter(path, tf.config) as w:
        w.write_scene(tf.scenes[0])
        raise RuntimeError("tracker crashed")
    assert list(tmp_path.iterdir()) == []


# --- models_info.json (the BOP file the project writes through posebop only) ----------------------------------

def test_models_info_round_trip_in_the_bundled_files_layout(tmp_path):
    infos = {2: ModelInfo(2, 0.12, np.array([-0.03, -0.02, -0.05]), np.array([0.06, 0.04, 0.1]),
                          symmetries_discrete=(np.diag([1.0, -1.0, -1.0, 1.0]),),
                          symmetries_continuous=((np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.001])),)),
             1: ModelInfo(1, 0.05, np.array([-0.01, -0.01, -0.02]), np.array([0.02, 0.02, 0.04]),
                          extra={"note": "kept"})}
    path = tmp_path / "models_info.json"
    write_models_info(path, infos)
    text = path.read_text()
    data = json.loads(text)
    assert list(data) == ["1", "2"] and text.startswith('{\n  "1": {\n    "diameter": 50.0,')
    assert data["2"]["symmetries_continuous"] == [{"axis": [0, 0, 1], "offset": [0, 0, 1]}]
    assert "0.0" not in json.dumps(data["2"]["symmetries_continuous"])  # whole numbers as BOP writes them
    assert list(data["2"])[-2:] == ["symmetries_continuous", "symmetries_discrete"] and data["1"]["note"] == "kept"
    back = read_models_info(path)
    assert back[2].diameter == pytest.approx(0.12) and np.allclose(back[2].symmetries_discrete[0],
                                                                   infos[2].symmetries_discrete[0])
    assert np.allclose(back[2].symmetries_continuous[0][1], [0, 0, 0.001])
    write_models_info(path, back)
    assert path.read_text() == text
