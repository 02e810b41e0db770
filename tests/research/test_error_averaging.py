"""The window averaging behind research.error_averaging: what a lag-free smoother over W frames can remove."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from research.error_averaging import averaging_table, main, window_average
from synth.measure.persistence import TrackErrors


def _track(errors_mm: np.ndarray, rot_rad: np.ndarray, frames: np.ndarray) -> TrackErrors:
    m = len(frames)
    view = np.tile([0.0, 0.0, 1.0], (m, 1))
    return TrackErrors(scene_id=0, gt_id=0, obj_id=1, reference="gt", n_frames=int(frames[-1]) + 1, frame=frames,
                       t_err=errors_mm, rotvec=rot_rad, angle=np.degrees(np.linalg.norm(rot_rad, axis=1)),
                       view=view, gross=np.zeros(m, bool))


def test_window_average_is_the_mean_of_the_frames_in_the_window() -> None:
    rng = np.random.default_rng(0)
    frames = np.array([0, 1, 2, 5, 6, 9, 10, 11])  # gaps: missed frames do not count as samples
    E = rng.normal(size=(len(frames), 4))
    for w in (1, 3, 5, 0):
        got = window_average(frames, E, w)
        for i, f in enumerate(frames):
            inside = (frames <= f) & (frames > f - w) if w else np.ones(len(frames), bool)  # 0: the whole track
            np.testing.assert_allclose(got[i], E[inside].mean(axis=0))


def test_white_errors_give_window_samples_and_a_constant_error_gives_one() -> None:
    rng = np.random.default_rng(1)
    n = 20000
    frames = np.arange(n)
    white = _track(rng.normal(size=(n, 3)), 0.01 * rng.normal(size=(n, 3)), frames)
    table = averaging_table([white], [1, 10])
    got = table["windows"]["10"]["independent_samples"]
    assert all(8.5 < got[a] < 11.5 for a in ("x", "y", "z", "rot")), got
    bias = _track(np.tile([2.0, -1.0, 5.0], (n, 1)) + 0.01 * rng.normal(size=(n, 3)),
                  np.tile([0.02, 0.0, 0.0], (n, 1)), frames)
    got = averaging_table([bias], [10, 0])["windows"]
    assert all(abs(got[w]["independent_samples"][a] - 1.0) < 0.01 for w in ("10", "0") for a in ("x", "z", "rot"))
    assert averaging_table([white], [5])["view_change_per_frame_deg"] == 0.0


@pytest.fixture(scope="module")
def measured(tmp_path_factory) -> tuple[Path, Path]:
    """A tiny generated dataset and its simulated estimates (with the simulator's record in the sidecar)."""
    from tests.research.test_experiments import _tiny

    root, (csv,) = _tiny(tmp_path_factory.mktemp("averaging"), scenes=1)
    return root, csv


def test_shuffle_in_time_moves_only_correct_errors_within_their_instance(measured, tmp_path) -> None:
    from posebop.formats.sidecar import read_sidecar, sidecar_path
    from posebop.results import read_results
    from posebop.scene import read_scene_gt
    from research.error_averaging import shuffle_in_time

    root, csv = measured
    out = tmp_path / "shuffled" / csv.name
    changed = shuffle_in_time(root, csv, out, seed=0)
    rows, _ = read_results(csv)
    new, _ = read_results(out)
    side = read_sidecar(sidecar_path(csv), len(rows))
    assert read_sidecar(sidecar_path(out), len(new)).n_px.tolist() == side.n_px.tolist()
    assert [(e.scene_id, e.im_id, e.obj_id, e.score) for e in new] == [(e.scene_id, e.im_id, e.obj_id, e.score)
                                                                       for e in rows]
    gt = read_scene_gt(root / "test" / "000000" / "scene_gt.json")
    errors: dict[int, list[list[np.ndarray]]] = {}
    for i, (a, b) in enumerate(zip(rows, new, strict=True)):
        if side.sim["error"][i] != "ok":
            np.testing.assert_array_equal(a.T_co, b.T_co)
            continue
        G = gt[a.im_id][side.sim["gt_id"][i]].T_co
        pair = errors.setdefault(side.sim["gt_id"][i], [[], []])
        for k, T in enumerate((a.T_co, b.T_co)):  # translation error and R_est R_gt^T, in the camera frame
            pair[k].append(np.concatenate([T[:3, 3] - G[:3, 3], (T[:3, :3] @ G[:3, :3].T).ravel()]))
    assert changed == sum(len(p[0]) for p in errors.values()) > 0
    moved = 0
    for before, after in errors.values():  # the same errors per instance, in another order
        key = lambda v: tuple(np.round(v, 9))  # noqa: E731
        assert sorted(map(key, before)) == sorted(map(key, after))
        moved += sum(not np.allclose(x, y) for x, y in zip(before, after, strict=True))
    assert moved > 0
    from research.error_averaging import averaging_figure

    png = averaging_figure(root, csv, None, tmp_path / "fig" / "averaging.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not (tmp_path / "fig" / csv.name).exists()


def test_bad_input_is_one_line_and_exit_2_with_nothing_written(measured, tmp_path, capsys) -> None:
    import shutil

    root, csv = measured
    plain = tmp_path / "plain" / csv.name  # estimates of another estimator: no simulator record to shuffle by
    plain.parent.mkdir()
    shutil.copy(csv, plain)
    out = tmp_path / "out" / "x.csv"
    cases = [
        ([str(root), str(plain), "--shuffle-out", str(out)], "sidecar"),
        ([str(root), str(csv), "--windows", "-5"], "--windows"),
        ([str(root), str(csv), "--track", str(tmp_path / "work")], "--scenes"),
        ([str(root), str(csv), "--track", str(tmp_path / "work"), "--scenes", "0", "--motion-noise", "1"],
         "--motion-noise"),
        ([str(tmp_path / "nope"), str(csv)], "nope"),
    ]
    for argv, named in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert "Traceback" not in err and len(err.splitlines()) == 1 and named in err, (argv, err)
    assert not out.exists() and not (tmp_path / "work").exists()
