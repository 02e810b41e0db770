"""``python -m poseeval eval DATASET RESULTS.csv ...``: the ``tracker eval`` subcommand on its own parser."""

import sys

from posecore.cli import ArgumentParser, add_common_options, run_cli
from poseeval.cli import add_parser

DESCRIPTION = ("Score 6D pose estimates (BOP results CSVs) against a BOP dataset with the BOP19 errors (VSD, MSSD, "
               "MSPD): average recall and precision. The same as 'tracker eval', without the tracker installed.")


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="python -m poseeval", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    add_common_options(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_cli("poseeval", build_parser(), argv, lambda args: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
