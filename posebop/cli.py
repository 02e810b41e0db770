"""What both command lines (``synth``, ``tracker``) share: exit codes, how a user error is reported, ``-v``, and
checks of numeric options and output paths made before any work starts.

Exit codes: 0 done; 1 ran and found problems (``synth validate``); 2 bad input (a config key, a dataset or results
file, an option): one line ``PROG: FILE[: line N]: problem`` on stderr, nothing written. A traceback means a bug
(or ``-v``, which adds the traceback to a user error).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from posebop.errors import UserError

EXIT_OK = 0
EXIT_PROBLEMS = 1
EXIT_BAD_INPUT = 2


def one_line(message: str) -> str:
    """A message on one line: its lines, stripped, joined with '; '."""
    return "; ".join(line.strip() for line in str(message).splitlines() if line.strip())


def _user_message(exc: BaseException) -> str | None:
    """The one-line message of an exception caused by the user's input, or None for a bug."""
    if isinstance(exc, UserError):
        return one_line(str(exc))
    # An OSError naming a path is the user's path (missing, unreadable, a file where a folder must be); an
    # OSError without one (a socket, a GL context) is not the user's fault.
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return None


def run_command(prog: str, command: Callable[[], int | None], verbose: bool = False) -> int:
    """Run ``command``; a user error prints one line ``PROG: message`` to stderr (and the traceback with
    ``verbose``) and returns 2; anything else propagates as the bug it is."""
    try:
        return int(command() or EXIT_OK)
    except (UserError, OSError) as exc:
        message = _user_message(exc)
        if message is None:
            raise
        if verbose:
            traceback.print_exception(exc)
        print(f"{prog}: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT


def add_verbose(parser: argparse.ArgumentParser) -> None:
    """``-v/--verbose`` on the parser and on each of its subcommands (``tracker -v run`` and ``tracker run -v``)."""
    helptext = "log progress details; print the traceback of an input error too"
    parser.add_argument("-v", "--verbose", action="store_true", help=helptext)
    for action in parser._actions:  # argparse keeps subparsers only here
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                if "--verbose" not in sub._option_string_actions:
                    # SUPPRESS: an absent -v after the subcommand must not reset one given before it
                    sub.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                                     help=helptext)


def check_number(option: str, value: float | None, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False) -> None:
    """UserError naming ``option`` unless ``value`` (None: not given, accepted) is finite and within
    ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    if value is None:
        return
    ok = math.isfinite(value) and (lo is None or (value > lo if lo_open else value >= lo)) and \
        (hi is None or value <= hi)
    if not ok:
        if lo is not None and hi is not None:
            want = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
        elif lo is not None:
            want = f"{'>' if lo_open else '>='} {lo:g}"
        else:
            want = f"<= {hi:g}"
        kind = "an integer" if isinstance(value, int) else "a finite number"
        raise UserError(f"{option}: must be {kind} {want}, got {value:g}")


def check_options(args: argparse.Namespace, ranges: dict[str, tuple[float | None, float | None, bool]]) -> None:
    """``check_number`` on each numeric option of ``args`` named in ``ranges`` (dest -> (lo, hi, lo excluded)),
    and on each number of a list-valued one; the message names the option as typed (``--max-frames``)."""
    for dest, (lo, hi, lo_open) in ranges.items():
        value = getattr(args, dest, None)
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                check_number("--" + dest.replace("_", "-"), v, lo, hi, lo_open)


def check_output_path(path: Path, option: str = "--out", folder: bool = False) -> None:
    """Refuse, before any work, an output path that cannot be written: an existing folder where a file goes
    (``folder=False``) or a file where a folder goes, a regular file among its parents, or a read-only parent."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise UserError(f"{option} {path}: is a file, not a folder")
    if not folder and path.is_dir():
        raise UserError(f"{option} {path}: is a folder; give a file name")
    for parent in path.parents:  # relative paths end with "."
        if parent.exists():
            if not parent.is_dir():
                raise UserError(f"{option} {path}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise UserError(f"{option} {path}: {parent} is not writable")
            return
