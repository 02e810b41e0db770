"""Real-stream stability counts on hand-made streams: id changes (and jumps), flicker, coverage, duplicates, the
followed output, still instances and stray outputs, jitter; our tracker on a tiny synthetic stream folder. The
authors' code is not needed."""

import json
import math
import pickle

import numpy as np
import pytest

from research.real_stream_stability import (
    Output,
    follow,
    instance_counts,
    main,
    still_instances,
    stream_counts,
    summary,
)
from research.real_streams import read_stream
from tracker.measurements import Frame
from tracker.types import Detection


def _T(x: float, deg: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    a = math.radians(deg)
    T[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return T


def test_counts_of_a_hand_made_sequence():
    o = lambda tid, x=0.0, deg=0.0: [Output(1, _T(x, deg), tid)]  # noqa: E731
    # frames:  0   1        2         3   4      5           6        7
    seq = [[], o(5), o(5, 0.001), [], o(5), o(7, 0.0, 30.0), o(7, 0.0, 30.0), o(8, 0.05, 30.0)]
    c = instance_counts(seq)
    assert (c.frames, c.covered, c.id_changes, c.id_jumps, c.flicker, c.duplicate_frames) == (8, 6, 2, 1, 1, 0)
    # same-track consecutive pairs: 1->2 (1 mm), 2->... off, 5->6 (0); 3->4 is off -> on, 4->5 another track
    assert c.jitter_mm == pytest.approx([1.0, 0.0])
    assert c.jitter_deg == pytest.approx([0.0, 0.0], abs=1e-6)
    assert instance_counts([o(3), [], o(4)]).id_changes == 1  # across a gap too
    assert instance_counts([o(3), o(3), []]).flicker == 1 and instance_counts([]).covered == 0


def test_the_followed_output_prefers_the_previous_track_then_the_nearest():
    a, b, c = Output(1, _T(0.0), 1), Output(1, _T(0.02), 2), Output(1, _T(0.3), 3)
    followed, dup = follow([[a], [b, a], [c, b], [c]])
    assert [f.track_id for f in followed] == [1, 1, 2, 3]  # kept 1; then 2 nearer than 3; then the only one
    assert dup == 2
    assert instance_counts([[a], [b, a], [c, b], [c]]).id_changes == 2


def _frame(im: int, dets) -> Frame:
    return Frame(0, im, im / 30.0, np.eye(4), tuple(Detection(obj, _T(x), 1000.0) for obj, x in dets))


def test_still_instances_stray_outputs_and_labels():
    frames = [_frame(k, [(7, 0.0), (7, 0.33), (9, 0.6)] + ([(7, 2.0)] if k == 0 else [])) for k in range(20)]
    inst = still_instances(frames)
    assert sorted(inst) == [7, 9] and len(inst[7]) == 2  # the one-off estimate at 2 m is no instance
    outs = {k: [Output(7, _T(0.0), 1), Output(7, _T(0.33), 2), Output(7, _T(1.0), 3)] for k in range(10)}
    per_label, stray = stream_counts(list(range(10)), outs, inst)
    assert stray == 10  # the output at 1 m belongs to no instance
    assert (per_label[7].covered, per_label[7].id_changes, per_label[7].duplicate_frames) == (20, 0, 0)
    assert per_label[9].covered == 0 and per_label[9].frames == 10
    # one instance per label: the two outputs of label 7 in each frame are duplicates of one instance
    per_label, stray = stream_counts(list(range(10)), {k: v[:2] for k, v in outs.items()}, None)
    assert (stray, per_label[7].covered, per_label[7].duplicate_frames) == (0, 10, 10)
    s = summary(per_label, stray)
    assert s["jitter_mm_median"] == 0.0 and s["jitter_pairs"] == 9


def _stream(folder, n=40):
    folder.mkdir()
    preds, counts, cam = [], [], {}
    for k in range(n):
        T = np.eye(4)
        T[:3, 3] = [0.02, -0.01, 0.6]
        preds.append({"Corn": [T], "Tuna": [T @ _T(0.2)]})
        counts.append({"Corn": [8000.0], "Tuna": [6000.0]})
        cam[str(k + 1)] = {"cam_K": [600.0, 0, 320, 0, 600.0, 240, 0, 0, 1], "cam_R_w2c": np.eye(3).ravel().tolist(),
                           "cam_t_w2c": [0.0, 0.0, 0.0], "depth_scale": 0.1}
    (folder / "frames_prediction.p").write_bytes(pickle.dumps(preds))
    (folder / "frames_px_counts.p").write_bytes(pickle.dumps(counts))
    (folder / "scene_camera.json").write_text(json.dumps(cam))
    return folder


def test_our_tracker_on_a_tiny_stream_folder(tmp_path, capsys):
    streams = _stream(tmp_path / "data")
    _stream(streams / "dynamic")
    assert len(read_stream(streams)) == 40
    out = tmp_path / "page.md"
    assert main(["--streams", str(streams), "--out", str(out)]) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    for name in ("static", "dynamic"):
        for preset, c in rep["streams"][name]["configs"].items():
            s = c["summary"]
            # two still objects seen in every frame: one track each, never an id change, no stray output
            assert s["id_changes"] == 0 and s["stray"] == 0, (name, preset)
        assert rep["streams"][name]["configs"][f"const-{'pose' if name == 'static' else 'velocity'}-recall"][
            "summary"]["covered"] > 0
    page = out.read_text()
    assert "python -m research.real_stream_stability --streams" in page and "| Corn |" in page
    assert main(["--out", str(tmp_path / "x.md")]) == 2  # neither --streams nor --authors-src
    assert "--streams DIR or --authors-src DIR" in capsys.readouterr().err
