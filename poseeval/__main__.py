"""``python -m poseeval eval DATASET RESULTS.csv ...``: the ``tracker eval`` subcommand on its own parser."""

import argparse
import logging
import sys

from posebop.cli import add_verbose, run_command
from poseeval.cli import add_parser


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m poseeval")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    add_verbose(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s")
    return run_command("tracker", lambda: args.func(args), args.verbose)


if __name__ == "__main__":
    sys.exit(main())
