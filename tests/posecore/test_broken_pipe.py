"""Every command's output piped into a reader that stops (``| head -1``): no traceback, exit 0 or 141 (the
status of a program ended by SIGPIPE), nothing printed by Python at exit.

One subprocess runs every command line (each program's --help and --version, every subcommand's --help, and
the commands that print data on a tiny dataset) with stdout on a pipe whose reading end is already closed: a
deterministic ``| head -0``, where a real ``head -1`` may or may not close before the writer has finished. Two
real pipelines into ``head`` run too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# program -> (module with main, module with build_parser)
PROGRAMS = {"synth": "synth.cli", "tracker": "tracker.cli", "estimate": "poseestimate.cli",
            "pandaloop": "pandaloop.cli", "poseeval": "poseeval.__main__", "research": "research.__main__",
            "research.report": "research.report"}

DRIVER = textwrap.dedent("""
    import importlib, io, json, os, sys
    from posecore.cli import walk_actions  # noqa: F401  (imports the shared CLI first)
    programs, data_commands, report = json.loads(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first byte
    saved_out, saved_err = os.dup(1), os.dup(2)
    results = []

    def subcommands(parser):
        import argparse
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                return list(dict.fromkeys(action.choices))
        return []

    jobs = []
    for prog, module in programs.items():
        parser = importlib.import_module(module).build_parser()
        jobs += [(prog, module, ["--help"]), (prog, module, ["--version"])]
        jobs += [(prog, module, [sub, "--help"]) for sub in subcommands(parser)]
    jobs += [(prog, programs[prog], argv) for prog, argv in data_commands]
    for n, (prog, module, argv) in enumerate(jobs):
        err_path = f"{report}.{n}.err"
        err_fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(w, 1)
        os.dup2(err_fd, 2)
        os.close(err_fd)
        sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), write_through=False)
        sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), write_through=True)
        try:
            code = importlib.import_module(module).main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException as exc:  # reported as what escaped
            import traceback
            traceback.print_exc()
            code = f"raised {type(exc).__name__}"
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            code = f"{code} + unflushed output"
        sys.stderr.flush()
        os.dup2(saved_out, 1)
        os.dup2(saved_err, 2)
        results.append({"prog": prog, "argv": argv, "code": code, "err": err_path})
    sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False))
    sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False))
    with open(report, "w") as f:
        json.dump(results, f)
""")


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    from synth.generate import generate_dataset
    from tests.synth.conftest import tiny_config

    out = tmp_path_factory.mktemp("pipe") / "Tiny"
    generate_dataset(tiny_config(), out, workers=1, progress=False)
    return out


def test_no_command_prints_a_traceback_when_its_reader_stops(tiny_dataset, tmp_path):
    ds = str(tiny_dataset)
    data = [["synth", ["validate", ds]], ["synth", ["stats", ds]], ["synth", ["configs"]],
            ["tracker", ["presets"]], ["pandaloop", ["configs"]]]
    report = tmp_path / "report.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "LP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(PROGRAMS), json.dumps(data), str(report)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr[-3000:]
    results = json.loads(report.read_text())
    bad = []
    for r in results:
        err = Path(r["err"]).read_text()
        if r["code"] not in (0, 141) or "Traceback" in err or "BrokenPipe" in err or err.strip():
            bad.append(f"{r['prog']} {' '.join(r['argv'])}: exit {r['code']}: {err.strip()[-400:]}")
    assert not bad, "\n".join(bad)
    assert len(results) > 30
    # the pipe was really closed under them: the commands that print were stopped, quietly
    assert sum(r["code"] == 141 for r in results) > 30


@pytest.mark.parametrize("pipeline", ["tracker presets | head -1", "synth validate {ds} | head -2",
                                      "tracker --help | head -1"])
def test_real_pipelines_into_head(tiny_dataset, pipeline):
    bin_dir = Path(sys.executable).parent
    cmd = pipeline.format(ds=tiny_dataset)
    prog = cmd.split()[0]
    cmd = cmd.replace(prog, str(bin_dir / prog), 1)
    proc = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "LP_NUM_THREADS": "1"})
    assert proc.stdout.strip(), proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode in (0, 141)
