"""``pandaloop``: the closed-loop Panda simulation (``pandaloop run CONFIG --out DIR``, ``pandaloop configs``)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from posecore.cli import ArgumentParser, add_common_options, progress_bar, run_cli, show_progress

DESCRIPTION = ("Closed-loop simulation of the paper's Panda tracking experiment: a hand camera, the simulated "
               "per-frame estimator, the tracker and a Cartesian impedance controller keeping a constant relative "
               "pose to a moving box; references from the per-frame estimates, the tracker and the ground truth.")


HEARTBEAT_S = 10.0  # wall seconds between progress lines when no bar is drawn (logs, pipes)


class Progress:
    """The run's progress: a bar in simulated seconds per variant on a terminal (stderr), otherwise (a log, a
    pipe) one line every ``HEARTBEAT_S`` wall seconds and one per finished variant, unless ``-q``."""

    def __init__(self, args: argparse.Namespace, bar, variants: tuple[str, ...], rate_hz: float):
        self.args, self.bar, self.variants, self.rate = args, bar, variants, rate_hz
        self.lines = not show_progress(args) and not getattr(args, "quiet", False)
        self._next = time.monotonic() + HEARTBEAT_S
        self._t0 = time.monotonic()

    def __call__(self, name: str, done: int, total: int) -> None:
        self.bar(done, total)
        if not self.lines:
            return
        now = time.monotonic()
        if done >= total or now >= self._next:
            self._next = now + HEARTBEAT_S
            i = self.variants.index(name) + 1 if name in self.variants else 0
            print(f"pandaloop run: {name} ({i}/{len(self.variants)}): {done / self.rate:.1f} of "
                  f"{total / self.rate:.1f} s simulated, {now - self._t0:.0f} s elapsed", file=sys.stderr, flush=True)


def cmd_run(args: argparse.Namespace) -> int:
    from pandaloop.config import load_run_config
    from pandaloop.outputs import summary_table
    from pandaloop.run import run_scenario
    from posecore.cli import check_output_path

    check_output_path(Path(args.out), "--out", folder=True)  # before any work: a file is never replaced
    cfg = load_run_config(args.config, args.set or [])
    with progress_bar(args, "simulating", "tick") as bar:
        progress = Progress(args, bar, cfg.variants, cfg.controller.rate_hz)
        summary = run_scenario(cfg, Path(args.out), str(args.config), progress, overwrite=args.overwrite)
    print(summary_table(summary), end="")
    print(f"-> {args.out} (run.h5, summary.json, summary.md, errors.png, control.png, jumps.png, video_*.mp4)")
    return 0


def cmd_configs(args: argparse.Namespace) -> int:
    from pandaloop.config import CONFIGS_DIR, config_names
    from posecore.resources import first_comment_line

    for name in config_names():
        print(f"{name}: {first_comment_line(CONFIGS_DIR / f'{name}.yaml')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="pandaloop", description=DESCRIPTION)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a closed-loop scenario (the three references) into a folder")
    r.add_argument("config", help="YAML file or a bundled scenario name (see 'pandaloop configs'), e.g. panda_tracking")
    r.add_argument("--out", required=True, help="output folder (written in a temporary folder, then renamed)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key (repeatable)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("configs", help="list the bundled scenarios")
    c.set_defaults(func=cmd_configs)
    add_common_options(p)
    return p


def main(argv: list[str] | None = None) -> int:
    return run_cli("pandaloop", build_parser(), argv, lambda args: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
