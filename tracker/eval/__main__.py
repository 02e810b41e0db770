"""``python -m tracker.eval eval DATASET RESULTS.csv ...``: the ``tracker eval`` subcommand on its own parser."""

import argparse
import sys

from tracker.eval.cli import add_parser


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tracker.eval")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
