"""Bad input is rejected (or repaired) with a counted warning, never a crash, and never harms other tracks."""

import numpy as np
import pytest

from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import load_preset
from tracker.tracker import Tracker
from tracker.types import Detection

FPS = 30.0


@pytest.fixture
def tracked():
    rng = np.random.default_rng(0)
    tr = Tracker(load_preset("const-velocity-recall"), RADIUS)
    T = pose((0.0, 0.0, 0.6))
    for k in range(20):
        tr.update(k / FPS, np.eye(4), [det(1, noisy(T, 40000.0, rng))])
    return tr, T, rng


def _main(tr):
    (s,) = tr.predict(19 / FPS)
    return s


def test_bad_detections_are_counted_and_other_tracks_unharmed(tracked):
    tr, T, rng = tracked
    before = _main(tr)
    nan = T.copy()
    nan[0, 3] = np.nan
    inf = T.copy()
    inf[1, 1] = np.inf
    shear = T.copy()
    shear[:3, :3] *= 1.5
    behind = T.copy()
    behind[2, 3] = -0.5
    bad = [Detection(1, nan, 1e4), Detection(1, inf, 1e4), Detection(1, shear, 1e4), Detection(99, T, 1e4),
           Detection(1, np.eye(3), 1e4), Detection(1, behind, 1e4), Detection(1, T, 1e4, float("nan")),
           Detection("x", T, 1e4)]
    tr.update(20 / FPS, np.eye(4), bad)
    st = tr.stats
    assert st["rejected_detection_bad_pose"] == 4
    assert st["rejected_detection_unknown_id"] == 1
    assert st["rejected_detection_behind_camera"] == 1
    assert st["rejected_detection_bad_score"] == 1
    assert st["rejected_detection_bad_id"] == 1
    after = _main(tr)
    assert np.allclose(after.T_wo, before.T_wo) and tr.n_tracks == 1


def test_bad_pixel_count_is_repaired(tracked):
    tr, T, rng = tracked
    tr.update(20 / FPS, np.eye(4), [Detection(1, noisy(T, 4e4, rng), float("nan"))])
    assert tr.stats["repaired_detection_bad_n_px"] == 1 and tr.stats["associated"] == 20


def test_bad_times_and_cameras_reject_the_frame(tracked):
    tr, T, rng = tracked
    before = _main(tr)
    z = [det(1, noisy(T, 4e4, rng))]
    tr.update(19 / FPS, np.eye(4), z)  # repeated
    tr.update(10 / FPS, np.eye(4), z)  # out of order
    tr.update(-1.0, np.eye(4), z)  # negative
    tr.update(float("nan"), np.eye(4), z)
    bad_cam = np.eye(4)
    bad_cam[0, 0] = np.nan
    tr.update(21 / FPS, bad_cam, z)
    tr.update(21 / FPS, np.ones((4, 4)), z)
    st = tr.stats
    assert st["rejected_frame_repeated_time"] == 1 and st["rejected_frame_out_of_order"] == 1
    assert st["rejected_frame_bad_time"] == 2 and st["rejected_frame_bad_camera"] == 2
    assert np.allclose(_main(tr).T_wo, before.T_wo) and st["associated"] == 19
    tr.update(22 / FPS, np.eye(4), None)  # empty frame, None accepted
    tr.update(23 / FPS, np.eye(4), [])
    assert st["empty_frames"] == 2 and tr.n_tracks == 1


def test_thousands_of_detections_in_one_frame(tracked):
    tr, T, rng = tracked
    cfg_cap = tr.config.tracks.max_detections_per_frame
    dets = [det(1, noisy(T, 4e4, rng), score=0.9)]
    for _ in range(5000):
        P = pose(tuple(rng.uniform(-1, 1, 2)) + (rng.uniform(0.3, 2.0),), tuple(rng.normal(size=3)))
        dets.append(det(int(rng.integers(1, 3)), P, score=float(rng.uniform(0, 0.8))))
    tr.update(20 / FPS, np.eye(4), dets)
    assert tr.stats["dropped_detections_over_cap"] >= 1000 and cfg_cap == 200
    assert tr.n_tracks <= tr.config.tracks.max_tracks
    main = [s for s in tr.predict(20 / FPS) if s.n_meas > 1]
    assert len(main) == 1 and np.linalg.norm(main[0].T_wo[:3, 3] - T[:3, 3]) < 0.01


def test_no_models_info_accepts_any_id():
    tr = Tracker(load_preset("const-pose-recall"), None)
    tr.update(0.0, np.eye(4), [det(12345, pose())])
    assert tr.n_tracks == 1
