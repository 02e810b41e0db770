"""The output options against flicker and id switches: ``output.hold_s`` keeps a confident track valid through
a missed detection that turns it off and on again without it, ``output.suppress_prefer: measurements`` keeps the
established track's output when a young duplicate is briefly more confident; both off by default, where the
output is the paper's rule exactly."""

import dataclasses

import numpy as np

from tests.tracker.helpers import RADIUS, det, noisy, pose
from tracker.config import OutputConfig, load_preset
from tracker.output import close_pairs, confidence_scores, output_flags, suppress
from tracker.tracker import Tracker

FPS = 30.0


def with_output(cfg, **values):
    return dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, **values))


def moving_run(cfg, missed=(), n=40, seed=1):
    """A constant-velocity track of an object moving at 0.1 m/s, detections missed in the frames ``missed``;
    returns the valid flag of its single track per frame (None: no track)."""
    rng = np.random.default_rng(seed)
    tr = Tracker(cfg, RADIUS)
    out = []
    for k in range(n):
        truth = pose((0.1 * k / FPS, 0.0, 0.6))
        tr.update(k / FPS, np.eye(4), [] if k in missed else [det(1, noisy(truth, 40000.0, rng))])
        states = tr.predict(k / FPS)
        assert len(states) <= 1
        out.append(states[0] if states else None)
    return out


def test_hold_keeps_output_through_a_missed_detection_that_flickers_it_by_default():
    cfg = load_preset("const-velocity-recall")
    probe = moving_run(with_output(cfg, tau_t=1.0, tau_r=1.0), missed=(30,))
    # thresholds between the established track's measured volume and its volume one missed frame later
    vt_meas, vt_miss = probe[29].vol_t, probe[30].vol_t
    assert vt_miss > vt_meas
    tight = with_output(cfg, tau_t=float(np.sqrt(vt_meas * vt_miss)), tau_r=1.0)
    default = [s.valid for s in moving_run(tight, missed=(30,))]
    assert default[29] and not default[30] and default[31]  # off and on again: a flicker
    held = [s.valid for s in moving_run(with_output(tight, hold_s=0.1), missed=(30,))]
    assert held[29] and held[30] and held[31]
    assert held[:30] == default[:30] and held[31:] == default[31:]  # only the missed frame changes
    # the hold is bounded: a second of missed detections is not held
    long_gap = [s.valid if s else False for s in moving_run(with_output(tight, hold_s=0.1), missed=range(30, 40))]
    assert long_gap[30] and long_gap[32] and not long_gap[34]


def test_prefer_measurements_keeps_the_established_duplicate():
    ids = np.array([1, 1])
    pos = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    vt, vr = np.array([2e-6, 1e-6]), np.array([1e-4, 1e-4])  # the second (young) track is more confident
    n_meas = np.array([50, 3])
    scores = confidence_scores(vt, vr, 1e-5, 1e-3)
    _, by_conf = output_flags(ids, pos, vt, vr, scores, OutputConfig(tau_t=1e-5, tau_r=1e-3), RADIUS, n_meas=n_meas)
    _, by_meas = output_flags(ids, pos, vt, vr, scores, OutputConfig(tau_t=1e-5, tau_r=1e-3,
                                                                     suppress_prefer="measurements"),
                              RADIUS, n_meas=n_meas)
    assert by_conf.tolist() == [False, True] and by_meas.tolist() == [True, False]


def test_default_output_is_the_papers_rule():
    rng = np.random.default_rng(0)
    n = 40
    ids = rng.integers(1, 3, n)
    pos = rng.uniform(-0.1, 0.1, (n, 3))
    vt, vr = 10 ** rng.uniform(-7, -4, n), 10 ** rng.uniform(-5, -2, n)
    cfg = OutputConfig(tau_t=1e-5, tau_r=1e-3)
    assert cfg.hold_s == 0.0 and cfg.suppress_prefer == "confidence"
    scores = confidence_scores(vt, vr, cfg.tau_t, cfg.tau_r)
    conf, valid = output_flags(ids, pos, vt, vr, scores, cfg, RADIUS, vt / 10, vr / 10, np.zeros(n),
                               rng.integers(1, 50, n))
    expected_conf = (vt < cfg.tau_t) & (vr < cfg.tau_r)
    assert conf.tolist() == expected_conf.tolist()
    assert valid.tolist() == suppress(ids, pos, scores, expected_conf, RADIUS).tolist()
    for name in ("const-velocity-recall", "const-velocity-precision", "const-pose-recall", "const-pose-precision"):
        o = load_preset(name).output  # the shipped presets leave both options off
        assert o.hold_s == 0.0 and o.suppress_prefer == "confidence"


def test_min_meas_confirms_a_track_after_that_many_measurements_and_unconfirmed_tracks_suppress_nothing():
    cfg = with_output(load_preset("const-velocity-recall"), tau_t=1.0, tau_r=1.0, min_meas=0)
    base = [s.valid for s in moving_run(cfg, n=12)]
    confirmed = moving_run(with_output(cfg, min_meas=5), n=12)
    assert all(base)  # loose thresholds: valid from the first frame on
    assert [s.valid for s in confirmed] == [s.n_meas >= 5 for s in confirmed] == [False] * 4 + [True] * 8
    assert [s.confident for s in confirmed][:4] == [False] * 4
    # a young duplicate more confident than an established one: not confirmed, it does not take the output
    ids, pos = np.array([1, 1]), np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    vt, vr, n_meas = np.array([2e-6, 1e-6]), np.array([1e-4, 1e-4]), np.array([50, 3])
    scores = confidence_scores(vt, vr, 1e-5, 1e-3)
    _, valid = output_flags(ids, pos, vt, vr, scores, OutputConfig(tau_t=1e-5, tau_r=1e-3, min_meas=5), RADIUS,
                            n_meas=n_meas)
    assert valid.tolist() == [True, False]
    assert OutputConfig().min_meas == 0  # the paper's rule by default; presets choose theirs in the tuning grid


def test_established_tracks_are_assigned_first_when_configured():
    # an established track at x = 0 and a young one at x = 0.03 (started by a duplicate); the next measurement
    # at x = 0.02 is nearer the young track: by default it takes it, with association.established_min_meas the
    # established track does
    cfg = load_preset("const-pose-recall")

    def run(k):
        c = dataclasses.replace(cfg, association=dataclasses.replace(cfg.association, established_min_meas=k))
        tr = Tracker(c, RADIUS)
        for i in range(20):
            tr.update(i / FPS, np.eye(4), [det(1, pose((0.0, 0.0, 0.6)))])
        tr.update(20 / FPS, np.eye(4), [det(1, pose((0.0, 0.0, 0.6))), det(1, pose((0.03, 0.0, 0.6)))])
        tr.update(21 / FPS, np.eye(4), [det(1, pose((0.02, 0.0, 0.6)))])
        return sorted(s.n_meas for s in tr.predict(21 / FPS))

    assert cfg.association.established_min_meas == 0
    assert run(0) == [2, 21]  # the young track took it
    assert run(5) == [1, 22]  # the established one did
    assert run(50) == [2, 21]  # no track is established yet: one assignment over all, as by default


def test_tiered_assignment_gives_the_first_tracks_their_pick():
    from tracker.association import assign_tiered

    cost = np.array([[1.0, 0.5], [np.inf, 3.0]])  # measurement 0 is nearer track 1; only track 1 gates m 1
    assert sorted(assign_tiered(cost, np.array([True, True]))) == [(0, 0), (1, 1)]
    assert sorted(assign_tiered(cost, np.array([False, True]))) == [(0, 1)]
    assert sorted(assign_tiered(cost, np.array([True, False]))) == [(0, 0), (1, 1)]


def test_the_scene_instances_limit_each_label_to_its_count_in_the_preferred_order():
    from tracker.output import limit_instances

    ids = np.array([1, 1, 1, 2, 2, 3])
    scores = np.array([0.2, 0.9, 0.5, 0.4, 0.8, 0.7])
    valid = np.array([True, True, True, True, False, True])
    # two of object 1 (the two most confident), one of object 2 (the invalid one neither counts nor returns),
    # none of object 3 (not in the scene)
    got = limit_instances(ids, valid, scores, {1: 2, 2: 1})
    assert got.tolist() == [False, True, True, True, False, False]
    # with the measurement counts the established track goes first, the score breaking ties
    n_meas = np.array([50, 2, 50, 1, 1, 1])
    assert limit_instances(ids, valid, scores, {1: 1, 2: 1}, n_meas).tolist() == [False, False, True, True, False,
                                                                                False]
    # through the output rule: after suppression, the same preference
    pos = np.array([[0, 0, 0.5], [0, 0, 0.8], [0.3, 0, 0.5], [0, 0, 0.5], [0, 0, 0.6], [0, 0, 0.5]], dtype=float)
    vt, vr = np.full(6, 1e-9), np.full(6, 1e-6)
    conf, v = output_flags(ids, pos, vt, vr, scores, OutputConfig(tau_t=1e-5, tau_r=1e-3), RADIUS,
                           instances={1: 1, 3: 1})
    assert conf.all() and v.tolist() == [False, True, False, False, False, True]


def test_suppression_acts_only_on_the_close_pairs_of_one_label():
    obj = np.array([1, 1, 2, 1, 2])
    pos = np.array([[0, 0, 0], [0.01, 0, 0], [0.005, 0, 0], [0.5, 0, 0], [0.6, 0, 0]], dtype=float)
    radius = {1: 0.05, 2: 0.05}
    assert close_pairs(obj, pos, radius) == [(0, 1)]  # another label or farther than the radius: no pair
    assert close_pairs(obj, pos, radius, scale=20.0) == [(0, 1), (0, 3), (1, 3), (2, 4)]
    rng = np.random.default_rng(3)
    for _ in range(50):  # without both tracks of the pair confident, every confident track is kept
        conf = rng.random(5) < 0.6
        scores = rng.random(5)
        keep = suppress(obj, pos, scores, conf, radius)
        if not (conf[0] and conf[1]):
            assert np.array_equal(keep, conf)
        else:
            assert keep.sum() == conf.sum() - 1 and keep[int(np.argmax(scores[:2]))]


def test_same_label_tracks_on_one_line_of_sight_are_duplicates_when_asked():
    """A gross depth error starts a track on the true one's view ray, farther away than the 3D radius: with
    ``output.suppress_line_of_sight`` the less confident of two same-label tracks on one line of sight is dropped,
    one beside it (off the line by more than the scaled radius) is not, nor another label."""
    view = np.array([1.0, 2.0, 0.5])  # the camera centre (world)
    ray = np.array([0.0, 0.6, 0.8])
    obj = np.array([1, 1, 1, 2])
    pos = np.stack([view + 0.6 * ray, view + 0.85 * ray + [0.01, 0, 0],  # 0.25 m behind, 1 cm off the ray
                    view + 0.6 * ray + [0.08, 0, 0],  # beside the first, 8 cm away
                    view + 0.9 * ray])  # another label on the ray
    radius = {1: 0.05, 2: 0.05}
    assert close_pairs(obj, pos, radius) == []
    assert close_pairs(obj, pos, radius, viewpoint=view, sight_scale=0.5) == [(0, 1)]
    assert close_pairs(obj, pos, radius, viewpoint=None, sight_scale=0.5) == []  # no camera: 3D only
    scores = np.array([0.2, 0.9, 0.5, 0.4])
    rule = OutputConfig(tau_t=1e-5, tau_r=1e-3, suppress_line_of_sight=0.5)
    vt, vr = np.full(4, 1e-7), np.full(4, 1e-5)
    _, valid = output_flags(obj, pos, vt, vr, scores, rule, radius, viewpoint=view)
    assert valid.tolist() == [False, True, True, True]  # the more confident of the pair keeps the output
    _, valid = output_flags(obj, pos, vt, vr, scores, OutputConfig(tau_t=1e-5, tau_r=1e-3), radius, viewpoint=view)
    assert valid.all()  # off by default (the paper's rule)
