"""Track-stability counts: onsets, flicker (re-onsets) and id changes of a hand-made sequence, and the matching
of valid outputs to ground-truth instances in a hand-made scene."""

import numpy as np

from research.stability import (
    NO_ID,
    Output,
    SceneGt,
    StabilitySettings,
    frame_events,
    scene_stability,
    sequence_counts,
)


def test_counts_of_a_hand_made_sequence():
    # frames:   0     1  2  3     4  5  6  7     8     9
    seq = [None, 5, 5, None, 5, 7, 7, None, None, 7]
    c = sequence_counts(seq)
    assert (c.frames, c.covered, c.onsets, c.reonsets, c.id_changes) == (10, 6, 3, 2, 1)
    ev = frame_events(seq)
    assert [e.onsets for e in ev] == [0, 1, 0, 0, 1, 0, 0, 0, 0, 1]
    assert [e.reonsets for e in ev] == [0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    assert [e.id_changes for e in ev] == [0, 0, 0, 0, 0, 1, 0, 0, 0, 0]
    # an id change across an off stretch counts; outputs without ids never change id
    assert sequence_counts([3, None, 4]).id_changes == 1
    assert sequence_counts([NO_ID, None, NO_ID, NO_ID]).id_changes == 0
    assert sequence_counts([]).onsets == 0 and sequence_counts([None, None]).reonsets == 0


def _pose(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def test_scene_matching_hidden_frames_and_false_outputs():
    gt = SceneGt()
    for im in range(4):  # two instances of label 1, 0.3 m apart; instance 1 hidden in frame 2
        gt.T_wo[im] = [_pose(0.0), _pose(0.3)]
        gt.obj_id[im] = [1, 1]
        gt.visib[im] = [1.0, 0.0 if im == 2 else 1.0]
    outputs = {
        0: [Output(1, _pose(0.01), 10), Output(1, _pose(0.29), 11)],
        1: [Output(1, _pose(0.31), 11), Output(1, _pose(0.15), 12)],  # 0.15: near neither -> false
        2: [Output(1, _pose(0.0), 13)],  # instance 0 taken over by track 13
        3: [Output(1, _pose(0.0), 13), Output(1, _pose(0.3), 11), Output(2, _pose(0.0), 14)],  # label 2: false
    }
    res = scene_stability(gt, outputs, StabilitySettings(max_t=0.05))
    a, b = (i["counts"] for i in res["instances"])
    assert (a.frames, a.covered, a.onsets, a.reonsets, a.id_changes) == (4, 3, 2, 1, 1)
    # instance 1: frame 2 hidden (neither on nor off), so no re-onset between frames 1 and 3
    assert (b.frames, b.covered, b.onsets, b.reonsets, b.id_changes) == (3, 3, 1, 0, 0)
    assert res["false"] == 2
    assert a.close == 3  # 1 cm off, no rotation error: within 2 cm / 15 deg


def test_rethresholding_refuses_output_options_it_cannot_apply():
    import dataclasses

    import pytest

    from posecore.errors import UserError
    from research.sweep import TrackOutputs
    from tracker.config import load_preset

    cfg = load_preset("const-velocity-recall")
    assert TrackOutputs({}).estimates_of(cfg, {}) == []
    held = dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, hold_s=0.1))
    with pytest.raises(UserError, match="hold_s"):
        TrackOutputs({}).estimates_of(held, {})


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from research.stability import main

    assert main([str(tmp_path), "--tracks", str(tmp_path / "missing.h5"), "--scenes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.h5" in err[0]
