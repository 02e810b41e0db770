"""``synth view`` / ``tracker view`` on a tiny rendered scene: the .rrd read back with rerun's own reader holds
the expected entities and frames; bad input is one line, exit 2, no file."""

from pathlib import Path

import numpy as np
import pytest

rerun = pytest.importorskip("rerun")


def _entities(rrd: Path) -> dict[str, set[int]]:
    """entity path -> the frame numbers logged on it (empty for static-only entities), read by rerun."""
    from rerun.chunk import RrdReader

    out: dict[str, set[int]] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        frames = out.setdefault(chunk.entity_path, set())
        if "frame" in chunk.timeline_names:
            frames.update(int(f) for f in chunk.to_record_batch().column("frame").to_pylist())
    return out


def test_synth_view_writes_camera_images_masks_meshes_and_occluder(tiny_dynamic_dataset, tmp_path):
    from synth.cli import main

    out = tmp_path / "scene.rrd"
    assert main([ "-q", "view", str(tiny_dynamic_dataset), "--scene", "0", "--out", str(out)]) == 0
    ents = _entities(out)
    frames = set(range(4))
    for path in ("/world/camera", "/world/camera/image", "/world/camera/image/rgb", "/world/camera/image/depth",
                 "/world/camera/image/segmentation", "/world/occluders"):
        assert ents[path] == frames, path
    gt = [p for p in ents if p.startswith("/world/gt/obj_")]
    assert len(gt) == 4 and all(ents[p] == frames for p in gt)
    assert "/world/camera_path" in ents


def test_synth_view_downscale_halves_the_images(tiny_dynamic_dataset, tmp_path):
    from rerun.chunk import RrdReader

    from synth.cli import main

    out = tmp_path / "small.rrd"
    assert main(["-q", "view", str(tiny_dynamic_dataset), "--scene", "0", "--out", str(out), "--downscale", "2"]) == 0
    res = [c.to_record_batch().column("Pinhole:resolution").to_pylist() for c in RrdReader(out).stream().to_chunks()
           if c.entity_path == "/world/camera/image" and not c.is_static]
    assert np.allclose(np.asarray(res[0]).reshape(-1, 2)[0], [80, 60])


def test_view_bad_scene_is_one_line_exit_2_and_no_file(tiny_dynamic_dataset, tmp_path, capsys):
    from synth.cli import main as synth_main
    from tracker.cli import main as tracker_main

    out = tmp_path / "bad.rrd"
    assert synth_main(["view", str(tiny_dynamic_dataset), "--scene", "7", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no scene 7" in err and len(err.splitlines()) == 1
    assert tracker_main(["view", str(tiny_dynamic_dataset), "--scene", "7", "--out", str(out)]) == 2
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_tracker_view_estimates_tracks_and_other_dataset_refused(tiny_dataset, tmp_path, capsys):
    from synth.cli import main as synth_main
    from tracker.cli import main as tracker_main

    assert synth_main(["-q", "measure", str(tiny_dataset), "--out", str(tmp_path / "est")]) == 0
    est = next((tmp_path / "est").glob("*.csv"))
    tracked = tmp_path / "tracked_Tiny-test.csv"
    assert tracker_main(["-q", "run", str(tiny_dataset), "--detections", str(est), "--preset",
                         "const-pose-recall", "--out", str(tracked)]) == 0
    out = tmp_path / "track.rrd"
    assert tracker_main(["-q", "view", str(tiny_dataset), "--scene", "0", "--estimates", str(est),
                         "--tracked", str(tracked), "--out", str(out)]) == 0
    ents = _entities(out)
    assert ents["/world/tracks"] == set(range(3))
    assert any(p.startswith("/world/estimates/obj_") for p in ents)
    from posebop.results import read_results

    assert any(p.startswith("/world/tracked/obj_") for p in ents) == bool(read_results(tracked)[0])
    assert "/world/estimates/labels" in ents

    other = tmp_path / "other_Other-test.csv"
    other.write_text("scene_id,im_id,obj_id,score,R,t,time\n3,0,1,0.9,1 0 0 0 1 0 0 0 1,0 0 500,-1\n")
    capsys.readouterr()
    assert tracker_main(["view", str(tiny_dataset), "--scene", "0", "--estimates", str(other),
                         "--out", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and "another dataset" in err and not (tmp_path / "x.rrd").exists()
