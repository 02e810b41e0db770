"""The tracker's reader of external estimates: a plain BOP results CSV without sidecar."""

import logging

import numpy as np

from posebop.results import Estimate, read_results, write_results
from posebop.scene import read_scene_camera
from posecore.geometry import invert
from tests.tracker.test_offline import make_dataset
from tracker.cli import main
from tracker.measurements import read_measurements, sidecar_path


def test_external_csv_without_sidecar_derives_npx_time_and_camera(tmp_path, caplog):
    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=12)
    rows, _ = read_results(det_csv)
    write_results(det_csv, [*rows, Estimate(0, 3, 99, 0.5, rows[0].T_co, rows[3].time)])  # object not in models
    assert not sidecar_path(det_csv).exists()
    with caplog.at_level(logging.WARNING, logger="tracker"):
        frames, rep = read_measurements(lay.root, det_csv, fps=10.0)
    assert rep.derived == [det_csv] and rep.unknown_objects == {99: 1}
    assert "obj_id 99" in caplog.text
    cams = read_scene_camera(lay.scene_file(0, "scene_camera.json"))
    fr = frames[0]
    assert [f.im_id for f in fr] == sorted(cams)
    for f in fr:
        assert f.t == f.im_id / 10.0
        assert np.allclose(f.T_wc, invert(cams[f.im_id].T_cw))
        assert all(d.obj_id == 1 and 500 < d.n_px < 640 * 480 for d in f.detections)
    assert fr[7].detections == () and len(fr[3].detections) == 1 and fr[3].rows == (3,)


def test_tracker_run_on_external_csv(tmp_path, capsys):
    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=12)
    out = tmp_path / "tracked_synth-test.csv"
    assert main(["run", str(lay.root), "--detections", str(det_csv), "--preset", "const-pose-recall",
                 "--out", str(out)]) == 0
    assert "derived" in capsys.readouterr().out
    rows, rep = read_results(out)
    assert rows and rep.skipped == 0
