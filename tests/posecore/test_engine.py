"""The local engine (no Ray needed) and the engine options of every command that fans out per-scene work."""

import pytest

from posecore import engine as engines
from posecore.errors import UserError


def _square_and_report(x: int, progress: engines.Progress = engines.NO_PROGRESS) -> int:
    for _ in range(x):
        progress.add(1)
    return x * x


@pytest.mark.parametrize("workers", [1, 2])
def test_local_engine_keeps_item_order_and_collects_reports(workers):
    """In process (one worker) and in a pool: each task's progress.add reaches the driver's on_report."""
    done, reported = [], []
    out = engines.LocalEngine(workers).map(_square_and_report, [3, 1, 2], on_done=lambda i, r: done.append(i),
                                           on_report=reported.append)
    assert out == [9, 1, 4]
    assert sorted(done) == [0, 1, 2]
    assert reported == [1] * 6  # one call per add, none merged or lost


def _progress_kind(_x: int, progress: engines.Progress = engines.NO_PROGRESS) -> bool:
    return progress is engines.NO_PROGRESS


@pytest.mark.parametrize("workers", [1, 2])
def test_a_task_gets_a_progress_only_where_someone_listens(workers):
    eng = engines.LocalEngine(workers)
    assert eng.map(_progress_kind, [0, 1]) == [True, True]  # called fn(item): its no-op default
    assert eng.map(_progress_kind, [0, 1], on_report=lambda n: None) == [False, False]
    engines.NO_PROGRESS.add(5)  # the no-op one takes any count


def test_engine_names_and_address_are_checked():
    assert isinstance(engines.make_engine("local", 2), engines.LocalEngine)
    with pytest.raises(UserError, match="--engine: unknown engine 'spark'"):
        engines.make_engine("spark")
    with pytest.raises(UserError, match="--address: only with --engine ray"):
        engines.make_engine("local", 1, "auto")
    assert engines.as_engine(3).workers == 3


@pytest.mark.parametrize("argv", [
    ["synth", "generate", "synth_hope_static", "--out", "X"],
    ["synth", "measure", "D", "--out", "X"],
    ["tracker", "run", "D", "--detections", "C", "--preset", "P", "--out", "X.csv"],
    ["tracker", "eval", "D", "R.csv"],
    ["research", "--static", "D"],
])
def test_every_fanning_out_command_takes_engine_and_address(argv):
    if argv[0] == "synth":
        from synth.cli import build_parser
    elif argv[0] == "tracker":
        from tracker.cli import build_parser
    else:
        from research.__main__ import build_parser
    args = build_parser().parse_args([*argv[1:], "--engine", "ray", "--address", "auto"])
    assert (args.engine, args.address) == ("ray", "auto")
    assert build_parser().parse_args(argv[1:]).engine == "local"


def test_address_without_ray_engine_is_bad_input(tmp_path, capsys):
    from synth.cli import main

    rc = main(["generate", "synth_hope_static", "--out", str(tmp_path / "x"), "--num-scenes", "1", "--frames", "1",
               "--address", "auto"])
    assert rc == 2
    assert "--address: only with --engine ray" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_an_address_where_no_cluster_answers_is_bad_input(tmp_path, capsys):
    """One line, exit 2, in seconds (Ray itself retries for minutes); without Ray: the line says to install it."""
    from synth.cli import main

    rc = main(["generate", "synth_hope_static", "--out", str(tmp_path / "x"), "--num-scenes", "1", "--frames", "1",
               "--engine", "ray", "--address", "127.0.0.1:1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "--address 127.0.0.1:1: no Ray cluster answers there" in err or "Ray is not installed" in err
    assert not (tmp_path / "x").exists()


def _pid(_x: int) -> int:
    import os
    import time

    time.sleep(0.05)  # both workers take a task
    return os.getpid()


def test_kept_pool_serves_later_maps_with_the_same_processes_until_closed():
    with engines.make_engine("local", 2) as eng:
        first = set(eng.map(_pid, range(4)))
        assert set(eng.map(_pid, range(4))) <= first  # what a worker keeps between tasks serves the next call
        reported = []
        assert eng.map(_square_and_report, [1, 2], on_report=reported.append) == [1, 4]
        assert sum(reported) == 3
        other = set(eng.map(_pid, range(4), env={"X_TEST_ENV": "1"}))  # another env: a pool of its own
        assert not other & first
        # alternating kinds of task (tracker runs, their scoring) starts no process after the first of each
        assert set(eng.map(_pid, range(4))) <= first
        assert set(eng.map(_pid, range(4), env={"X_TEST_ENV": "1"})) <= other
    assert not eng._pools  # closed: no process left
