"""The conventions every command line shares (posecore.cli): the scene-list syntax, one-line usage errors with exit
2, -q/-v/--version, help text on every option without markup, progress bars, exit codes in --help and 130 on
Ctrl-C. Each is checked on all four command lines: synth, tracker, python -m poseeval, python -m research."""

from __future__ import annotations

import argparse
import importlib.metadata
import io
import subprocess
import sys
from pathlib import Path

import pytest

from posecore.cli import (
    EXIT_CODES_HELP,
    package_version,
    parse_scene_list,
    progress_bar,
    run_command,
    show_progress,
    walk_actions,
)
from poseeval.__main__ import build_parser as poseeval_parser
from poseeval.__main__ import main as poseeval_main
from research.__main__ import build_parser as research_parser
from research.__main__ import main as research_main
from synth.cli import build_parser as synth_parser
from synth.cli import main as synth_main
from tracker.cli import build_parser as tracker_parser
from tracker.cli import main as tracker_main

ROOT = Path(__file__).resolve().parents[2]
PARSERS = {"synth": synth_parser, "tracker": tracker_parser, "poseeval": poseeval_parser,
           "research": research_parser}
MAINS = {"synth": synth_main, "tracker": tracker_main, "poseeval": poseeval_main, "research": research_main}


class TtyStream(io.StringIO):
    """A stream that says it is a terminal, as stderr does in an interactive shell."""

    def isatty(self) -> bool:
        return True


def _one_line_error(capsys, main, argv: list[str], prog: str) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: ") and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(("text", "ids"), [("0,1,2", [0, 1, 2]), ("3-9", [3, 4, 5, 6, 7, 8, 9]),
                                           ("0,3-5", [0, 3, 4, 5]), ("7", [7]), (" 2, 0 ", [2, 0]), ("4-4", [4])])
def test_scene_lists_take_ids_and_inclusive_ranges_in_the_order_given(text, ids):
    assert parse_scene_list(text) == ids


@pytest.mark.parametrize(("text", "says"), [("0,x", "'x' is not a scene id"), ("-1", "a negative id"),
                                            ("0,,1", "an empty item"), ("5-2", "runs backwards; write 2-5"),
                                            ("1-2-3", "'1-2-3' is not a scene id"), ("0-3,2", "scene 2 is given twice"),
                                            ("", "an empty item")])
def test_a_bad_scene_list_is_refused_naming_the_text(text, says):
    with pytest.raises(argparse.ArgumentTypeError, match=says):
        parse_scene_list(text)


# A --scenes option of each command line and where it goes in the argv (nothing is read: parsing fails first)
SCENE_OPTIONS = {
    "synth measure": (synth_main, "synth", ["measure", "DS", "--out", "O", "--scenes"]),
    "synth stats": (synth_main, "synth", ["stats", "DS", "--scenes"]),
    "tracker run": (tracker_main, "tracker", ["run", "DS", "--detections", "D.csv", "--preset", "P", "--out", "O",
                                              "--scenes"]),
    "tracker eval": (tracker_main, "tracker", ["eval", "DS", "R.csv", "--scenes"]),
    "python -m poseeval eval": (poseeval_main, "poseeval", ["eval", "DS", "R.csv", "--scenes"]),
    "python -m research": (research_main, "research", ["--static", "DS", "--score-scenes"]),
}


@pytest.mark.parametrize("command", list(SCENE_OPTIONS))
def test_every_scene_option_has_the_same_syntax_and_refuses_bad_lists_with_one_line(command, capsys, tmp_path):
    main, prog, argv = SCENE_OPTIONS[command]
    flag = argv[-1]
    line = _one_line_error(capsys, main, [*argv, "0,3-x"], prog)
    assert flag in line and "'0,3-x'" in line and "0,1,2 or 3-9" in line
    line = _one_line_error(capsys, main, [*argv, "4-1"], prog)
    assert flag in line and "write 1-4" in line
    parser = PARSERS[prog]()
    args = parser.parse_args([a if a != "DS" else str(tmp_path) for a in argv] + ["0,3-5"])
    assert getattr(args, flag.lstrip("-").replace("-", "_")) == [0, 3, 4, 5]
    help_text = next(a.help for where, a in walk_actions(parser) if where == command and flag in a.option_strings)
    assert "e.g. 0,1,2 or 3-9 or 0,3-5" in help_text


def test_the_older_space_separated_scene_list_still_parses_where_it_did():
    args = tracker_parser().parse_args(["run", "DS", "--detections", "D", "--preset", "P", "--out", "O",
                                        "--scenes", "3", "4", "6-7"])
    assert args.scenes == [3, 4, 6, 7]
    with pytest.raises(Exception, match="scene 4 is given twice"):
        tracker_parser().parse_args(["run", "DS", "--detections", "D", "--scenes", "3-5", "4"])
    # tracker eval takes one token: the results files may follow the option
    args = tracker_parser().parse_args(["eval", "DS", "--scenes", "0,1", "A.csv", "B.csv"])
    assert args.scenes == [0, 1] and [p.name for p in args.results] == ["A.csv", "B.csv"]


def test_synth_generate_counts_scenes_with_num_scenes_and_points_an_old_scenes_there(capsys):
    args = synth_parser().parse_args(["generate", "c.yaml", "--out", "O", "--num-scenes", "3"])
    assert args.num_scenes == 3
    line = _one_line_error(capsys, synth_main, ["generate", "c.yaml", "--out", "O", "--scenes", "3"], "synth")
    assert "--scenes" in line and "--num-scenes N" in line


@pytest.mark.parametrize("prog", list(MAINS))
def test_usage_errors_are_one_line_with_exit_2(prog, capsys):
    before = {"synth": ["validate", "DS"], "tracker": ["presets"], "poseeval": ["eval", "DS", "R.csv"],
              "research": []}[prog]
    line = _one_line_error(capsys, MAINS[prog], [*before, "--no-such-option"], prog)
    assert "--no-such-option" in line and "--help" in line


@pytest.mark.parametrize("prog", list(MAINS))
def test_version_is_the_installed_distributions(prog, capsys):
    with pytest.raises(SystemExit) as exc:
        MAINS[prog](["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out.endswith(" " + importlib.metadata.version("temporal-pose")) and out == \
        f"{PARSERS[prog]().prog} {package_version()}"


def test_version_falls_back_to_the_source_tree_outside_an_installation():
    # a clean interpreter that cannot see the installed metadata (-I: no site-packages, no PYTHONPATH)
    code = (f"import sys; sys.path.insert(0, {str(ROOT)!r}); import importlib.metadata as m; "
            "m.version = lambda name: (_ for _ in ()).throw(m.PackageNotFoundError(name)); "
            "from posecore.cli import package_version; import posecore; "
            "print(package_version() == posecore.__version__ != '')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "True", proc.stderr


@pytest.mark.parametrize("prog", list(PARSERS))
def test_every_argument_of_every_subcommand_has_help_text(prog):
    missing = [f"{where} {a.option_strings or a.dest}" for where, a in walk_actions(PARSERS[prog]())
               if a.help != argparse.SUPPRESS and not (a.help or "").strip()]
    assert not missing


def _all_help(parser: argparse.ArgumentParser) -> dict[str, str]:
    helps = {parser.prog: parser.format_help()}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                helps.update(_all_help(sub))
    return helps


@pytest.mark.parametrize("prog", list(PARSERS))
def test_help_output_is_plain_text_with_the_exit_codes(prog):
    for where, text in _all_help(PARSERS[prog]()).items():
        for markup in ("``", "`", ":func:", ":class:", ":mod:", ":meth:", "**", "Thin:"):
            assert markup not in text, (where, markup)
        assert " ".join(EXIT_CODES_HELP.split()) in " ".join(text.split()), where
        assert "130 interrupted" in " ".join(text.split())


@pytest.mark.parametrize("prog", list(PARSERS))
def test_quiet_and_verbose_go_before_or_after_the_subcommand(prog):
    parser = PARSERS[prog]()
    base = {"synth": ["validate", "DS"], "tracker": ["presets"], "poseeval": ["eval", "DS", "R.csv"],
            "research": []}[prog]
    plain = parser.parse_args(base)
    assert plain.quiet is False and plain.verbose is False
    for argv in (["-q", "-v", *base], [*base, "-q", "-v"], ["--quiet", *base, "--verbose"]):
        args = parser.parse_args(argv)
        assert args.quiet is True and args.verbose is True, argv


def test_progress_bars_only_on_a_terminal_and_never_with_quiet():
    loud, quiet = argparse.Namespace(quiet=False), argparse.Namespace(quiet=True)
    assert show_progress(loud, TtyStream()) and not show_progress(quiet, TtyStream())
    assert not show_progress(loud, io.StringIO())  # a log file or a pipe
    for args, stream, drawn in ((loud, TtyStream(), True), (quiet, TtyStream(), False), (loud, io.StringIO(), False)):
        with progress_bar(args, "frames", "fr", stream=stream, mininterval=0) as progress:
            for k in range(1, 6):
                progress(k, 5)
            for k in range(1, 3):  # a second batch of another size starts afresh
                progress(k, 2)
        text = stream.getvalue()
        assert ("frames" in text and "5/5" in text and "2/2" in text) == drawn, text


def test_a_heartbeat_line_where_stderr_is_not_a_terminal_and_not_quiet():
    loud, quiet = argparse.Namespace(quiet=False), argparse.Namespace(quiet=True)
    for args, stream, beats in ((loud, io.StringIO(), True), (quiet, io.StringIO(), False),
                                (loud, TtyStream(), False)):
        with progress_bar(args, "frames", "fr", stream=stream, mininterval=0, heartbeat_s=0.0) as progress:
            for k in range(1, 5):
                progress(k, 4)
        lines = [ln for ln in stream.getvalue().splitlines() if ln.startswith("frames: ")]
        assert (lines[-1:] == ["frames: 4/4 (100 %) after 0 s"] and len(lines) == 4) == beats, stream.getvalue()
    stream = io.StringIO()  # the default interval: nothing for a run shorter than it
    with progress_bar(loud, "frames", "fr", stream=stream) as progress:
        progress(1, 2)
    assert stream.getvalue() == ""


def test_tracker_run_and_replay_draw_progress_on_a_terminal(tmp_path, capsys, monkeypatch):
    from tests.tracker.test_offline import make_dataset

    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=12)
    out = tmp_path / "tracked_synth-test.csv"
    run = ["run", str(lay.root), "--detections", str(det_csv), "--preset", "const-pose-recall", "--out", str(out)]
    for quiet in (False, True):
        stream = TtyStream()
        monkeypatch.setattr(sys, "stderr", stream)
        assert tracker_main([*run, *(["-q"] if quiet else [])]) == 0
        assert ("frames" in stream.getvalue() and "/12" in stream.getvalue()) != quiet, stream.getvalue()
    stream = TtyStream()
    monkeypatch.setattr(sys, "stderr", stream)
    assert tracker_main(["replay", *run[1:6], "--speed", "20", "--in-process"]) == 0
    assert "scene 0" in stream.getvalue() and "/12" in stream.getvalue()


def test_the_library_reports_progress_frame_by_frame(tmp_path):
    from posebop.models import read_models_info
    from tests.tracker.test_offline import make_dataset
    from tracker.config import load_config
    from tracker.measurements import read_measurements
    from tracker.offline import run_dataset
    from tracker.replay import replay

    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=9)
    cfg = load_config(preset="const-pose-recall")
    calls: list[tuple[int, int]] = []
    summary = run_dataset(lay.root, det_csv, cfg, tmp_path / "t_synth-test.csv",
                          progress=lambda k, n: calls.append((k, n)))
    assert calls == [(k, summary.frames) for k in range(1, summary.frames + 1)] and summary.frames == 9
    frames = read_measurements(lay.root, det_csv)[0][0]
    calls.clear()
    replay(frames, cfg, read_models_info(lay.models_dir / "models_info.json"), speed=20, in_process=True,
           progress=lambda k, n: calls.append((k, n)))
    assert calls == [(k, len(frames)) for k in range(1, len(frames) + 1)]


def test_ctrl_c_exits_130_with_one_line_and_a_bug_propagates(capsys):
    def interrupted() -> int:
        raise KeyboardInterrupt

    assert run_command("tracker", interrupted) == 130
    assert capsys.readouterr().err.strip() == "tracker: interrupted"
    assert run_command("synth", interrupted, interrupted="interrupted: rerun to resume") == 130
    assert capsys.readouterr().err.strip() == "synth: interrupted: rerun to resume"
    with pytest.raises(ZeroDivisionError):  # a bug is not bad input: its traceback, exit 1 from Python
        run_command("tracker", lambda: 1 // 0)


def test_readme_documents_the_exit_codes():
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("### Exit codes"):]
    for code in ("| 0 |", "| 1 |", "| 2 |", "| 130 |"):
        assert code in table


def test_research_reports_progress_run_by_run(tmp_path):
    from research.sweep import run_configs
    from tests.tracker.test_offline import make_dataset
    from tracker.config import load_config

    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=6)
    jobs = [(name, det_csv, load_config(preset=name)) for name in ("const-pose-recall", "const-velocity-recall")]
    calls: list[tuple[int, int]] = []
    h5s = run_configs(lay.root, jobs, tmp_path / "runs", [0], workers=1, log=lambda _: None,
                      progress=lambda k, n: calls.append((k, n)))
    assert calls == [(1, 2), (2, 2)] and all(h5s[name].is_file() for name, _, _ in jobs)
