"""The paper's operating-point rule: the precision-recall points of a sweep, their Pareto front, and the
recall- and precision-oriented choices with the fallback where no point meets the rule."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

KINDS = ("recall", "precision")


# ------------------------------------------------------------------------------------------------ the rule
@dataclass(frozen=True)
class OperatingPoint:
    tau_t: float
    tau_r: float
    recall: float
    precision: float
    min_meas: int = 0  # the confirmation count (output.min_meas) of the point


def pareto_front(points: Sequence[OperatingPoint]) -> list[OperatingPoint]:
    """Points not dominated in (recall, precision), sorted by recall."""
    front = [p for p in points if not any((q.recall >= p.recall and q.precision > p.precision)
                                          or (q.recall > p.recall and q.precision >= p.precision) for q in points)]
    return sorted(front, key=lambda p: p.recall)


def meets_rule(kind: str, point: OperatingPoint, per_frame: tuple[float, float]) -> bool:
    """Whether ``point`` satisfies the paper's constraint for ``kind``: recall-oriented needs precision >= the
    per-frame precision, precision-oriented needs recall >= the per-frame recall."""
    r0, p0 = per_frame
    return point.precision >= p0 if kind == "recall" else point.recall >= r0


def choose(points: Sequence[OperatingPoint], per_frame: tuple[float, float]) -> dict[str, OperatingPoint]:
    """The paper's rule: recall-oriented = max recall with precision >= per-frame precision; precision-oriented
    = max precision with recall >= per-frame recall. Where no point qualifies, the closest one: the highest
    precision (recall-oriented) or the highest recall (precision-oriented); :func:`meets_rule` tells which."""
    rec = [p for p in points if meets_rule("recall", p, per_frame)]
    pre = [p for p in points if meets_rule("precision", p, per_frame)]
    return {
        "recall": max(rec, key=lambda p: (p.recall, p.precision)) if rec else max(points, key=lambda p: p.precision),
        "precision": max(pre, key=lambda p: (p.precision, p.recall)) if pre else max(points, key=lambda p: p.recall),
    }


def fallback_text(kind: str, per_frame: tuple[float, float]) -> str:
    """What the rule fell back to when it could not be met."""
    r0, p0 = per_frame
    if kind == "recall":
        return (f"no operating point reached the per-frame precision {p0:.3f} on the tuning scenes; "
                "fell back to the point with the highest precision")
    return (f"no operating point reached the per-frame recall {r0:.3f} on the tuning scenes; "
            "fell back to the point with the highest recall")
