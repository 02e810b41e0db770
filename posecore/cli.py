"""What every command line of the project (``synth``, ``tracker``, ``python -m poseeval``, ``python -m research``)
shares, so that the same option means the same thing everywhere: the parser class, exit codes, how a user error
is reported, ``-q/-v/--version``, the scene-list syntax, progress bars, and checks of numeric options and output
paths made before any work starts.

Exit codes: 0 done; 1 another failure (a bug, shown with its traceback; ``synth validate``: problems found); 2 bad
input (a config key, a dataset or results file, an option, a usage error): one line ``PROG: FILE[: line N]:
problem`` on stderr, nothing written (``-v`` adds the traceback); 130 interrupted (Ctrl-C); 141 the reader of the
output went away (``| head -1``): no traceback, as a program killed by SIGPIPE.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import logging
import math
import os
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from posecore.errors import UserError

EXIT_OK = 0
EXIT_PROBLEMS = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: the status a shell shows for a program whose reader stopped reading

DISTRIBUTION = "temporal-pose"

# The --help epilog of every command line (README "Exit codes" says the same).
EXIT_CODES_HELP = ("exit status: 0 done; 1 another failure (a bug, shown with its traceback, or problems found "
                   "by a check); 2 bad input (one line on stderr naming the file, key or option; nothing written); "
                   "130 interrupted (Ctrl-C); 141 the output's reader stopped (| head)")

SCENES_SYNTAX = "comma-separated scene ids and ranges, e.g. 0,1,2 or 3-9 or 0,3-5"

# What a library function calls to report progress: progress(done, total), done counting up to total.
Progress = Callable[[int, int], None]


def package_version() -> str:
    """The installed distribution's version (its metadata), or the source tree's when it is not installed."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        from posecore import __version__

        return __version__


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with the project's conventions: a usage error (unknown option, missing or malformed
    value) is a UserError, so that it is reported like any other bad input: one line, exit status 2.
    Subparsers made with ``add_subparsers`` are of this class too."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("epilog", EXIT_CODES_HELP)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UserError(f"{message} (see '{self.prog} --help')")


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


def _stop_writing() -> int:
    """The reader of stdout (or stderr) is gone (``| head -1``): stop quietly. stdout and stderr are pointed at
    /dev/null first, otherwise Python prints a second traceback when it flushes stdout at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (OSError, ValueError, AttributeError):  # a stream without a descriptor (a test's capture)
            pass
    os.close(devnull)
    return EXIT_BROKEN_PIPE


def run_command(prog: str, command: Callable[[], int | None], verbose: bool = False,
                interrupted: str = "interrupted") -> int:
    """Run ``command``; a user error prints one line ``PROG: message`` to stderr (and the traceback with
    ``verbose``) and returns 2; Ctrl-C prints ``PROG: interrupted`` (or ``interrupted``) and returns 130; a closed
    output pipe returns 141 silently; anything else propagates as the bug it is (Python exits with 1 and the
    traceback)."""
    try:
        code = int(command() or EXIT_OK)
        sys.stdout.flush()  # a closed pipe shows here, not in Python's flush at exit
        return code
    except BrokenPipeError:
        return _stop_writing()
    except (UserError, OSError) as exc:
        message = _user_message(exc)
        if message is None:
            raise
        if verbose:
            traceback.print_exception(exc)
        print(f"{prog}: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: {interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED


def run_cli(prog: str, parser: argparse.ArgumentParser, argv: Sequence[str] | None,
            command: Callable[[argparse.Namespace], int | None], interrupted: str = "interrupted") -> int:
    """Parse ``argv`` with ``parser`` (a usage error is bad input: one line, 2), set up logging from ``-q/-v``
    and run ``command(args)`` under :func:`run_command`."""
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit:  # --help, --version: printed; flushed here so that a closed pipe is seen here
            sys.stdout.flush()
            raise
    except UserError as exc:
        print(f"{prog}: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        return _stop_writing()
    verbose = bool(getattr(args, "verbose", False))
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(message)s")
    return run_command(prog, lambda: command(args), verbose, interrupted)


_QUIET_HELP = "no progress bars (they are also off when stderr is not a terminal)"
_VERBOSE_HELP = "log progress details; print the traceback of an input error too"


def _parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """``parser`` and its subcommands' parsers, depth first."""
    yield parser
    for action in parser._actions:  # argparse keeps subparsers only here
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # an alias maps to the same parser
                yield from _parsers(sub)


def add_common_options(parser: argparse.ArgumentParser) -> None:
    """``--version`` on ``parser``; ``-q/--quiet`` and ``-v/--verbose`` on it and on each of its subcommands
    (``tracker -v run`` and ``tracker run -v`` both work). Call after the subcommands are added."""
    parser.add_argument("--version", action="version", version=f"{parser.prog} {package_version()}",
                        help="print the version and exit")
    for p in _parsers(parser):
        top = p is parser
        for flags, helptext in ((("-q", "--quiet"), _QUIET_HELP), (("-v", "--verbose"), _VERBOSE_HELP)):
            if flags[1] not in p._option_string_actions:
                # SUPPRESS on subcommands: an absent -v after the subcommand must not reset one given before it
                p.add_argument(*flags, action="store_true", default=False if top else argparse.SUPPRESS,
                               help=helptext)


def walk_actions(parser: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.Action]]:
    """(parser prog, action) for every argument of ``parser`` and of its subcommands."""
    for p in _parsers(parser):
        for action in p._actions:
            if not isinstance(action, argparse._SubParsersAction):
                yield p.prog, action


def parse_scene_list(text: str) -> list[int]:
    """Scene ids from ``0,1,2``, ``3-9`` or ``0,3-5`` (ranges inclusive; order kept); ArgumentTypeError
    naming the text for anything else (a negative id, an empty item, a range that runs backwards, a repeat)."""
    ids: list[int] = []
    for item in str(text).split(","):
        item = item.strip()
        lo, sep, hi = item.partition("-")
        try:
            first, last = int(lo), int(hi if sep else lo)
        except ValueError:
            what = "a negative id" if item.startswith("-") else f"'{item}' is not a scene id or range" if item \
                else "an empty item"
            raise argparse.ArgumentTypeError(f"'{text}': {what}; give {SCENES_SYNTAX} (ids >= 0)") from None
        if last < first:
            raise argparse.ArgumentTypeError(f"'{text}': range {item} runs backwards; write {last}-{first}")
        ids.extend(range(first, last + 1))
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:
        raise argparse.ArgumentTypeError(f"'{text}': scene {repeated[0]} is given twice")
    return ids


class _SceneListAction(argparse.Action):
    """Joins the scene lists of the tokens (``0,1 2`` is ``0,1,2``: the older space-separated form still works)
    and refuses a scene given twice."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        lists = values if self.nargs == "+" else [values]
        joined = [sid for ids in lists for sid in ids]
        if len(set(joined)) != len(joined):
            twice = next(sid for sid in joined if joined.count(sid) > 1)
            raise argparse.ArgumentError(self, f"scene {twice} is given twice")
        setattr(namespace, self.dest, joined)


def add_scenes_option(parser: argparse.ArgumentParser, flag: str = "--scenes", default_text: str = "every scene",
                      what: str = "scenes to use", spaces: bool = True,
                      default: list[int] | None = None) -> argparse.Action:
    """The scene-list option (``--scenes 0,1,2`` / ``3-9`` / ``0,3-5``; a list of ints, ``default`` when absent)
    with the same syntax and help on every command. ``spaces``: also take the older ``--scenes 0 1 2``; leave it
    off where a positional argument may follow the option."""
    return parser.add_argument(flag, type=parse_scene_list, nargs="+" if spaces else None, action=_SceneListAction,
                               default=default, metavar="IDS",
                               help=f"{what}: {SCENES_SYNTAX} (default: {default_text})")


class _RenamedOption(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None) -> None:
        raise argparse.ArgumentError(self, self.const)


def add_renamed_option(parser: argparse.ArgumentParser, old: str, new: str, why: str) -> None:
    """A hidden ``old`` option that refuses with the name to use instead (a usage error: one line, exit 2)."""
    parser.add_argument(old, action=_RenamedOption, nargs="?", const=f"renamed to {new} ({why})",
                        dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def show_progress(args: argparse.Namespace, stream: TextIO | None = None) -> bool:
    """Whether to draw progress bars: not with ``-q``, and only when ``stream`` (default stderr) is a terminal
    (tqdm's own rule), so that logs and pipes get no bar."""
    stream = sys.stderr if stream is None else stream
    return not getattr(args, "quiet", False) and hasattr(stream, "isatty") and stream.isatty()


HEARTBEAT_S = 30.0  # how often a run whose stderr is not a terminal says how far it is


@contextmanager
def progress_bar(args: argparse.Namespace, desc: str, unit: str, stream: TextIO | None = None,
                 mininterval: float = 0.1, heartbeat_s: float = HEARTBEAT_S) -> Iterator[Progress]:
    """A tqdm bar on stderr (when :func:`show_progress`) driven by a library's ``progress(done, total)``
    callback; a call with another total, or with ``done`` going back, starts the bar afresh (a new batch).
    Where stderr is not a terminal (a log, a pipe, a batch job) and ``-q`` is not given, a heartbeat line
    ``DESC: DONE/TOTAL (P %) after S s`` every ``heartbeat_s`` instead, so that a long run is seen to be alive."""
    import time

    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    drawn = show_progress(args, stream)
    bar = tqdm(desc=desc, unit=unit, file=stream, disable=not drawn, leave=False,
               mininterval=mininterval, dynamic_ncols=True)
    heartbeat = not drawn and not getattr(args, "quiet", False)
    start = time.monotonic()
    last = [start]

    def report(done: int, total: int) -> None:
        if bar.total != total or done < bar.n:
            bar.reset(total=total)
        bar.update(done - bar.n)
        now = time.monotonic()
        if heartbeat and now - last[0] >= heartbeat_s and total:
            last[0] = now
            print(f"{desc}: {done}/{total} ({100.0 * done / total:.0f} %) after {now - start:.0f} s", file=stream,
                  flush=True)

    try:
        yield report
    finally:
        bar.close()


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


ENGINE_HELP = ("where the per-scene work runs: local (this machine: --workers processes; the default) or ray (one "
               "Ray task per scene on a Ray cluster, see --address; the same output bytes)")
ADDRESS_HELP = ("with --engine ray: the Ray cluster to use (auto: the one 'ray start' runs on this machine, or "
                "HOST:PORT, ray://HOST:PORT); default: start a local Ray instance of --workers CPUs. Every node "
                "must mount the dataset and output folders at the same path (a shared filesystem)")


def add_engine_options(parser: argparse.ArgumentParser) -> None:
    """``--engine local|ray`` and ``--address ADDR``, the same on every command that fans out per-scene work
    (posecore.engine)."""
    from posecore.engine import ENGINES

    parser.add_argument("--engine", choices=ENGINES, default="local", help=ENGINE_HELP)
    parser.add_argument("--address", default=None, metavar="ADDR", help=ADDRESS_HELP)


def engine_from_args(args: argparse.Namespace, workers: int | None = None):
    """The :class:`posecore.engine.Engine` of ``--engine/--address`` with ``workers`` (default ``args.workers``,
    else 1); use it as a context manager so that a Ray instance it started is stopped."""
    from posecore.engine import make_engine

    if workers is None:
        workers = getattr(args, "workers", None) or 1
    return make_engine(getattr(args, "engine", "local"), workers, getattr(args, "address", None))
