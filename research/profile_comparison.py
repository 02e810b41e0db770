"""``python -m research.profile_comparison NEW.json OLD.json``: the rows of two ``make experiments`` results
(``experiments.json``) side by side, for estimates of two profiles: recall / precision (mean +- sd over seeds) of
every method, and the change. Only the setups of ``--estimator`` (default ``cosypose``) are compared, in OLD those
of ``--old-estimator`` (default: the same name)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from posecore.cli import ArgumentParser, add_common_options, run_cli
from posecore.errors import UserError


def _load(path: Path) -> list[dict]:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: not a readable experiments.json ({exc})") from None
    if not isinstance(data, list) or not all(isinstance(s, dict) and "table" in s for s in data):
        raise UserError(f"{path}: not an experiments.json written by python -m research")
    return data


def _cell(r: dict) -> str:
    return f"{r['recall']:.3f} ± {r['recall_std']:.3f} / {r['precision']:.3f} ± {r['precision_std']:.3f}"


def comparison_table(new: list[dict], old: list[dict], estimator: str = "cosypose", new_name: str = "new",
                     old_name: str = "old", old_estimator: str | None = None) -> str:
    """A markdown table: per dataset and method, old and new recall / precision and their change (the setups of
    ``estimator`` in ``new``, of ``old_estimator`` (default ``estimator``) in ``old``)."""
    lines = [f"| dataset | method | {old_name} recall / precision | {new_name} recall / precision | change |",
             "|---|---|---|---|---|"]
    old_est = old_estimator or estimator
    old_by = {s["dataset"]: s for s in old if s["estimator"] == old_est}
    for s in new:
        if s["estimator"] != estimator or s["dataset"] not in old_by:
            continue
        for method, row in s["table"].items():
            o = old_by[s["dataset"]]["table"].get(method)
            if o is None:
                continue
            lines.append(f"| {s['dataset']} | {method} | {_cell(o)} | {_cell(row)} | "
                         f"{row['recall'] - o['recall']:+.3f} / {row['precision'] - o['precision']:+.3f} |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m research.profile_comparison",
                       description="Two make-experiments results side by side (recall / precision per row).")
    p.add_argument("new", type=Path, help="experiments.json of the new estimates")
    p.add_argument("old", type=Path, help="experiments.json of the estimates to compare with")
    p.add_argument("--estimator", default="cosypose", help="the setups' estimator name (default cosypose)")
    p.add_argument("--old-estimator", default=None, help="the estimator name in OLD (default: --estimator)")
    p.add_argument("--names", nargs=2, default=["new", "old"], metavar=("NEW", "OLD"), help="column names")
    add_common_options(p)
    return p


def _run(args: argparse.Namespace) -> int:
    new, old = _load(args.new), _load(args.old)
    old_est = args.old_estimator or args.estimator
    for path, data, est in ((args.new, new, args.estimator), (args.old, old, old_est)):
        if not any(s["estimator"] == est for s in data):
            raise UserError(f"{path}: no setup of estimator '{est}' (it has: "
                            f"{', '.join(sorted({s['estimator'] for s in data}))})")
    print(comparison_table(new, old, args.estimator, *args.names, old_estimator=args.old_estimator))
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("profile_comparison", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
