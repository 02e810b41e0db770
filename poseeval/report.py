"""Tables (Markdown) and JSON for evaluation results."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from poseeval.metrics import metric
from poseeval.scoring import EvalSettings, FileResult


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f}"


def _columns(metrics: Sequence[str]) -> list[tuple[str, str]]:
    cols = [("AR", "AR")] + [(f"AR_{m}", f"AR {metric(m).label}") for m in metrics]
    cols += [("precision", "precision")] + [(f"precision_{m}", f"precision {metric(m).label}") for m in metrics]
    return cols


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = lambda cells: "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(header), sep] + [line(r) for r in rows])


def summary_table(results: Sequence[FileResult]) -> str:
    """One row per results file: AR and precision (in %) overall and per metric, targets and submitted
    estimates. Precision is the mean over thresholds of matched / submitted, not an area under a PR curve."""
    metrics = results[0].metrics if results else ()
    cols = _columns(metrics)
    rows = []
    for r in results:
        s = r.summary()
        rows.append([r.name] + [_fmt(s[k]) for k, _ in cols] + [str(s["targets"]), str(s["submitted"])])
    return _table(["method"] + [c for _, c in cols] + ["targets", "submitted"], rows)


def breakdown_table(result: FileResult, by: str = "object") -> str:
    """Per-object (``by='object'``) or per-scene (``'scene'``) AR / precision of one results file (in %)."""
    s = result.summary()
    part = s["per_object"] if by == "object" else s["per_scene"]
    cols = _columns(result.metrics)
    rows = [[str(k)] + [_fmt(v[c]) for c, _ in cols] + [str(v["targets"]), str(v["submitted"])]
            for k, v in sorted(part.items())]
    return _table([("obj_id" if by == "object" else "scene_id")] + [c for _, c in cols] + ["targets", "submitted"],
                  rows)


def counts_line(result: FileResult) -> str:
    c = result.counts
    keys = ("rows", "skipped", "outside_scenes", "not_evaluated", "evaluated", "beyond_top", "ignored", "submitted")
    return f"{result.name}: " + ", ".join(f"{k} {c.get(k, 0)}" for k in keys)


def to_json(results: Sequence[FileResult], settings: EvalSettings, dataset: str) -> dict:
    """Everything in one JSON-ready dict: settings, per file the summary (with per-threshold curves and
    breakdowns), counts and skipped rows (line, message)."""
    st = asdict(settings)
    st["metrics"] = list(settings.metrics)
    out = {"dataset": str(dataset), "settings": st, "results": []}
    for r in results:
        s = r.summary()
        s["per_object"] = {str(k): v for k, v in s["per_object"].items()}
        s["per_scene"] = {str(k): v for k, v in s["per_scene"].items()}
        out["results"].append({"name": r.name, "path": r.path, "summary": s, "counts": r.counts,
                               "problems": [{"line": n, "message": m} for n, m in r.problems]})
    return out


def write_json(path: Path, data: dict) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=False)
        fh.write("\n")
    os.replace(tmp, path)
