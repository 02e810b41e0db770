"""The tracker's Python API on bad arguments: a wrong kind of argument raises a clear TypeError before anything
changes (so the corrected retry at the same t is taken), bad data is skipped and counted, never raised, and
predict refuses a time it cannot extrapolate to. Real GTSAM, real worker process for RealtimeTracker."""

import logging
from dataclasses import dataclass

import numpy as np
import pytest

from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import load_preset
from tracker.realtime import RealtimeTracker
from tracker.tracker import Tracker
from tracker.types import Detection

FPS = 30.0
T_OBJ = pose((0.0, 0.0, 0.6))


@pytest.fixture
def tracked():
    """A tracker with one track after 10 frames (t = 0 .. 9/30 s)."""
    rng = np.random.default_rng(0)
    tr = Tracker(load_preset("const-pose-recall"), RADIUS)
    for k in range(10):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(T_OBJ, 40000.0, rng))])
    assert tr.stats["associated"] == 9
    return tr


def _good() -> list[Detection]:
    return [det(1, noisy(T_OBJ, 40000.0, np.random.default_rng(1)))]


T_NEXT = 10 / FPS


@dataclass(frozen=True)
class NoPixels:
    """A detection record from another library: no ``n_px``."""

    obj_id: int
    T_co: np.ndarray


# ------------------------------------------------------------------ wrong kinds: TypeError, nothing changes
WRONG_KINDS = {
    "t_string": (lambda: ("0.5", np.eye(4), _good()), "t must be a real number"),
    "t_none": (lambda: (None, np.eye(4), _good()), "t must be a real number"),
    "t_vector": (lambda: (np.array([T_NEXT, T_NEXT]), np.eye(4), _good()), "t must be a real number"),
    "camera_none": (lambda: (T_NEXT, None, _good()), "T_wc must be a 4x4 array"),
    "camera_string": (lambda: (T_NEXT, "identity", _good()), "T_wc must be a 4x4 array"),
    "camera_ragged": (lambda: (T_NEXT, [[1.0, 0.0], [0.0]], _good()), "T_wc must be a 4x4 array"),
    "detections_number": (lambda: (T_NEXT, np.eye(4), 5), "detections must be"),
    "detections_string": (lambda: (T_NEXT, np.eye(4), "obj 1"), "detections must be"),
    "detections_mapping": (lambda: (T_NEXT, np.eye(4), {"obj_id": 1, "T_co": T_OBJ}), "detections must be"),
}


@pytest.mark.parametrize("case", sorted(WRONG_KINDS))
def test_wrong_kind_of_argument_raises_before_any_state_change(tracked, case):
    make, message = WRONG_KINDS[case]
    stats_before, snap_before = dict(tracked.stats), tracked.snapshot()
    with pytest.raises(TypeError, match=message):
        tracked.update(*make())
    assert dict(tracked.stats) == stats_before and tracked.snapshot() is snap_before
    assert tracked.last_update_time == 9 / FPS
    tracked.update(T_NEXT, np.eye(4), _good())  # the corrected retry at the same t is taken
    assert tracked.stats["associated"] == 10 and tracked.last_update_time == T_NEXT


# ------------------------------------------------------------------ bad frames: skipped, counted, retry taken
def _reflection() -> np.ndarray:
    T = np.eye(4)
    T[0, 0] = -1.0  # orthonormal, det -1: not a rotation
    return T


BAD_FRAMES = {
    "t_nan": ((float("nan"), np.eye(4)), "rejected_frame_bad_time"),
    "t_inf": ((float("inf"), np.eye(4)), "rejected_frame_bad_time"),
    "t_negative": ((-1.0, np.eye(4)), "rejected_frame_bad_time"),
    "t_beyond_float": ((10**400, np.eye(4)), "rejected_frame_bad_time"),
    "camera_nan": ((T_NEXT, np.full((4, 4), np.nan)), "rejected_frame_bad_camera"),
    "camera_3x3": ((T_NEXT, np.eye(3)), "rejected_frame_bad_camera"),
    "camera_reflection": ((T_NEXT, _reflection()), "rejected_frame_bad_camera"),
    "camera_bad_last_row": ((T_NEXT, np.ones((4, 4))), "rejected_frame_bad_camera"),
}


@pytest.mark.parametrize("case", sorted(BAD_FRAMES))
def test_bad_frame_is_counted_and_the_retry_at_the_same_time_is_taken(tracked, case):
    (t, T_wc), key = BAD_FRAMES[case]
    tracked.update(t, T_wc, _good())  # never raises for bad data
    assert tracked.stats[key] == 1 and tracked.stats["associated"] == 9
    assert tracked.last_update_time == 9 / FPS  # not advanced by the skipped frame
    tracked.update(T_NEXT, np.eye(4), _good())
    assert tracked.stats["associated"] == 10 and tracked.stats["rejected_frame_repeated_time"] == 0


# ------------------------------------------------------------------ bad detections: dropped and counted
def _scaled() -> np.ndarray:
    T = T_OBJ.copy()
    T[:3, :3] *= 1.1
    return T


def _nan_translation() -> np.ndarray:
    T = T_OBJ.copy()
    T[2, 3] = np.nan
    return T


def _far() -> np.ndarray:
    return pose((0.0, 0.0, 500.0))


BAD_DETECTIONS = {
    "missing_n_px": (lambda: NoPixels(1, T_OBJ), "rejected_detection_missing_field"),
    "none_item": (lambda: None, "rejected_detection_missing_field"),
    "number_item": (lambda: 3.5, "rejected_detection_missing_field"),
    "rotation_scaled": (lambda: Detection(1, _scaled(), 4e4), "rejected_detection_bad_pose"),
    "rotation_reflection": (lambda: Detection(1, _reflection() @ T_OBJ, 4e4), "rejected_detection_bad_pose"),
    "translation_nan": (lambda: Detection(1, _nan_translation(), 4e4), "rejected_detection_bad_pose"),
    "pose_not_numbers": (lambda: Detection(1, "T_co", 4e4), "rejected_detection_bad_pose"),
    "score_text": (lambda: Detection(1, T_OBJ, 4e4, "high"), "rejected_detection_bad_score"),
    "beyond_max_range": (lambda: Detection(1, _far(), 4e4), "rejected_detection_beyond_max_range"),
    "pose_beyond_float": (lambda: Detection(1, [[10**400] * 4] * 4, 4e4), "rejected_detection_bad_pose"),
    "id_fractional": (lambda: Detection(1.5, T_OBJ, 4e4), "rejected_detection_bad_id"),
    "id_text": (lambda: Detection("1", T_OBJ, 4e4), "rejected_detection_bad_id"),
    "n_px_beyond_float": (lambda: Detection(1, T_OBJ, 10**400), "repaired_detection_bad_n_px"),
    "n_px_text": (lambda: Detection(1, T_OBJ, "many"), "repaired_detection_bad_n_px"),
}


@pytest.mark.parametrize("case", sorted(BAD_DETECTIONS))
def test_bad_detection_is_counted_and_the_good_one_beside_it_is_used(tracked, case):
    make, key = BAD_DETECTIONS[case]
    tracked.update(T_NEXT, np.eye(4), [make(), *_good()])  # never raises for bad data
    st = tracked.stats
    assert st[key] == 1 and st["detections"] == 12
    assert st["associated"] == 10 and tracked.last_update_time == T_NEXT
    repaired = key.startswith("repaired")  # used (with the largest sigma): it starts a second track
    assert tracked.n_tracks == 1 + repaired


# ------------------------------------------------------------------ accepted containers
CONTAINERS = {
    "single_detection": lambda d: d[0],
    "tuple": tuple,
    "generator": lambda d: (x for x in d),
    "object_array": lambda d: np.array(d, dtype=object),
    "none": lambda d: None,
}


@pytest.mark.parametrize("case", sorted(CONTAINERS))
def test_detections_in_any_reasonable_container(tracked, case):
    tracked.update(T_NEXT, np.eye(4), CONTAINERS[case](_good()))
    if case == "none":
        assert tracked.stats["empty_frames"] == 1 and tracked.stats["associated"] == 9
    else:
        assert tracked.stats["associated"] == 10 and tracked.stats["detections"] == 11
    assert tracked.last_update_time == T_NEXT


# ------------------------------------------------------------------ predict refuses times it cannot serve
@pytest.mark.parametrize(("t", "error"), [(float("nan"), ValueError), (float("inf"), ValueError),
                                          (-float("inf"), ValueError), ("1.0", TypeError), (None, TypeError)])
def test_predict_refuses_a_time_it_cannot_extrapolate_to(tracked, t, error):
    with pytest.raises(error, match="predict: t must be"):
        tracked.predict(t)
    with pytest.raises(error, match="predict: t must be"):
        Tracker(load_preset("const-pose-recall"), RADIUS).predict(t)  # also without any track
    (s,) = tracked.predict(1.0)
    assert s.valid and s.t == 1.0


def test_warnings_say_how_many_and_keep_coming(tracked, caplog):
    with caplog.at_level(logging.WARNING, logger="tracker"):
        for _ in range(12):
            tracked.update(float("nan"), np.eye(4), _good())
    msgs = [r.getMessage() for r in caplog.records if "rejected_frame_bad_time" in r.getMessage()]
    assert len(msgs) == 2 and "1 so far" in msgs[0] and "10 so far" in msgs[1], msgs
    assert tracked.stats["rejected_frame_bad_time"] == 12


# ------------------------------------------------------------------ RealtimeTracker: the same contract
@pytest.fixture(scope="module")
def realtime():
    with RealtimeTracker(load_preset("const-pose-recall"), RADIUS) as rt:
        yield rt


def test_realtime_same_contract(realtime):
    rt = realtime
    assert rt.update(0.0, np.eye(4), _good()[0], wait=True)  # one Detection, not a list
    sent = rt.stats["updates_sent"]
    for args in ((None, np.eye(4), _good()), (0.1, None, _good()), (0.1, np.eye(4), 7)):
        with pytest.raises(TypeError):
            rt.update(*args)
    assert rt.stats["updates_sent"] == sent and rt.last_update_time == 0.0  # nothing sent
    assert rt.update(0.1, np.eye(4), [NoPixels(1, T_OBJ), *_good()], wait=True)
    st = rt.stats
    assert st["rejected_detection_missing_field"] == 1 and st["associated"] == 1 and st["worker_errors"] == 0
    with pytest.raises(ValueError, match="predict: t must be finite"):
        rt.predict(float("nan"))
    (s,) = rt.predict(0.2)
    assert s.n_meas == 2 and rt.alive
