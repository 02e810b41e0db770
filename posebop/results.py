"""BOP results CSV: ``scene_id,im_id,obj_id,score,R,t,time`` with R row-major and t in millimetres.

Reading checks what bop_toolkit checks (the header, 7 columns, equal ``time`` within an image, the file-name
convention) and more: every bad row is reported with its line number, and is either rejected (``strict=True``)
or skipped and counted, never silently used. A UTF-8 byte-order mark (what spreadsheet programs write) is
accepted; a file that is not UTF-8 text or whose header differs (also only in column order) is refused.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.poses import pose_from_bop, pose_to_bop
from posecore.geometry import is_rotation, nearest_rotation

HEADER = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")


@dataclass(frozen=True)
class Estimate:
    """One pose estimate: ``T_co`` (4x4, metres) of object ``obj_id`` in image ``(scene_id, im_id)``."""

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    T_co: np.ndarray
    time: float = -1.0


@dataclass
class ReadReport:
    """What was wrong in a results file: ``(line number, message)`` per skipped row; ``kept_lines``: the line
    number of each estimate returned, in order (so that sidecars and error messages can refer to rows)."""

    path: Path
    problems: list[tuple[int, str]] = field(default_factory=list)
    kept_lines: list[int] = field(default_factory=list)

    @property
    def skipped(self) -> int:
        return len(self.problems)

    def summary(self, limit: int = 10) -> str:
        lines = [f"{self.path}: line {n}: {msg}" for n, msg in self.problems[:limit]]
        if len(self.problems) > limit:
            lines.append(f"... and {len(self.problems) - limit} more")
        return "\n".join(lines)


_NAME_RE = re.compile(r"^(?P<method>[^_]+)_(?P<dataset>[^_-]+)-(?P<split>[^_]+)\.csv$")


def results_name(method: str, dataset: str, split: str) -> str:
    """``{method}_{dataset}-{split}.csv`` with '_' and '-' removed from method and dataset (BOP convention)."""
    clean = [str(x).replace("_", "").replace("-", "") for x in (method, dataset)]
    return f"{clean[0]}_{clean[1]}-{split}.csv"


def parse_results_name(path: Path) -> tuple[str, str, str]:
    """``(method, dataset, split)`` from ``{method}_{dataset}-{split}.csv``; BopFormatError if it does not fit."""
    m = _NAME_RE.match(Path(path).name)
    if not m:
        raise BopFormatError(f"{path}: results file name must be METHOD_DATASET-SPLIT.csv with no '_' in "
                             "METHOD or DATASET")
    return m["method"], m["dataset"], m["split"]


def _fmt(x: float) -> str:
    return repr(float(x))


def write_results(path: Path, estimates: Iterable[Estimate]) -> int:
    """Write estimates as a BOP results CSV (atomically); returns the number of rows.

    Every row of one image gets the same ``time`` (the first one seen for that image), as bop_toolkit requires.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    times: dict[tuple[int, int], float] = {}
    n = 0
    with open(tmp, "w", newline="") as fh:
        fh.write(",".join(HEADER) + "\n")
        for e in estimates:
            R, t = pose_to_bop(e.T_co)
            key = (int(e.scene_id), int(e.im_id))
            time = times.setdefault(key, float(e.time))
            fh.write(f"{key[0]},{key[1]},{int(e.obj_id)},{_fmt(e.score)},{' '.join(map(_fmt, R))},"
                     f"{' '.join(map(_fmt, t))},{_fmt(time)}\n")
            n += 1
    os.replace(tmp, path)
    return n


def read_results(path: Path, strict: bool = True, rotation_tol: float = 1e-2) -> tuple[list[Estimate], ReadReport]:
    """Read a results CSV. ``strict``: the first bad row raises BopFormatError with its line number;
    otherwise bad rows are skipped and listed in the report. Rotations are re-orthonormalised when within
    ``rotation_tol`` of a rotation (CSV rounding), rejected beyond."""
    path = Path(path)
    if not path.is_file():
        raise BopFormatError(f"{path}: results file is missing")
    report = ReadReport(path)
    rows: list[Estimate] = []
    image_time: dict[tuple[int, int], tuple[float, int]] = {}

    def bad(line_no: int, msg: str) -> None:
        if strict:
            raise BopFormatError(f"{path}: line {line_no}: {msg}")
        report.problems.append((line_no, msg))

    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")  # -sig: a leading byte-order mark is dropped, not read as part of a name
    except UnicodeDecodeError as exc:
        line_no = raw[:exc.start].count(b"\n") + 1
        raise BopFormatError(f"{path}: line {line_no}: not UTF-8 text (byte "
                             f"0x{raw[exc.start]:02x}); a results file is a CSV text file") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != HEADER:
            got = ",".join(header) if header else "an empty line"
            raise BopFormatError(f"{path}: line 1: header must be {','.join(HEADER)} (in this order), got {got}")
        for line_no, cols in enumerate(reader, start=2):
            if not cols:
                continue
            if len(cols) != 7:
                bad(line_no, f"expected 7 columns, got {len(cols)}")
                continue
            try:
                scene_id, im_id, obj_id = int(cols[0]), int(cols[1]), int(cols[2])
                score = float(cols[3])
                R = np.array([float(v) for v in cols[4].split()], dtype=np.float64)
                t = np.array([float(v) for v in cols[5].split()], dtype=np.float64)
                time = float(cols[6])
            except ValueError as exc:
                bad(line_no, f"not a number ({exc})")
                continue
            if R.size != 9 or t.size != 3:
                bad(line_no, f"R needs 9 values and t 3, got {R.size} and {t.size}")
                continue
            if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t)) and math.isfinite(score)
                    and math.isfinite(time)):
                bad(line_no, "NaN or infinite value")
                continue
            R = R.reshape(3, 3)
            if not is_rotation(R, rotation_tol):
                bad(line_no, "R is not a rotation matrix")
                continue
            R = nearest_rotation(R)
            key = (scene_id, im_id)
            if key in image_time and image_time[key][0] != time:
                bad(line_no, f"time {time} differs from {image_time[key][0]} on line {image_time[key][1]} for "
                             f"the same image (bop_toolkit requires one time per image)")
                continue
            image_time.setdefault(key, (time, line_no))
            rows.append(Estimate(scene_id, im_id, obj_id, score, pose_from_bop(R.reshape(9), t), time))
            report.kept_lines.append(line_no)
    except csv.Error as exc:  # e.g. a NUL byte or an unterminated quote
        raise BopFormatError(f"{path}: line {reader.line_num}: not a CSV row ({exc})") from None
    return rows, report


def unknown_id_problem(e: Estimate, images: Mapping[int, Collection[int]], objects: Collection[int]) -> str | None:
    """Why an estimate does not belong to a dataset whose images per scene are ``images`` and whose objects are
    ``objects`` (unknown scene_id, im_id or obj_id), or None when it does."""
    if e.scene_id not in images:
        return f"unknown scene_id {e.scene_id}"
    if e.im_id not in images[e.scene_id]:
        return f"unknown im_id {e.im_id} in scene {e.scene_id}"
    if e.obj_id not in objects:
        return f"unknown obj_id {e.obj_id} (not in models_info.json)"
    return None


def _line_list(lines: Sequence[int], limit: int) -> str:
    shown = ", ".join(map(str, lines[:limit]))
    return ("line " if len(lines) == 1 else "lines ") + shown + (", ..." if len(lines) > limit else "")


def summarize_problems(problems: Sequence[tuple[int, str]], max_reasons: int = 8, max_lines: int = 5) -> list[str]:
    """Skipped rows by reason, most frequent first: ``'REASON: N row(s) (lines a, b, ...)'`` per reason, the first
    ``max_lines`` line numbers of each, at most ``max_reasons`` reasons (then a count of the others)."""
    by_reason: dict[str, list[int]] = {}
    for line_no, msg in problems:
        by_reason.setdefault(msg, []).append(line_no)
    order = sorted(by_reason.items(), key=lambda kv: (-len(kv[1]), kv[1][0]))
    out = [f"{msg}: {len(ls)} row{'s' if len(ls) > 1 else ''} ({_line_list(sorted(ls), max_lines)})"
           for msg, ls in order[:max_reasons]]
    if len(order) > max_reasons:
        rest = sum(len(ls) for _, ls in order[max_reasons:])
        out.append(f"... and {len(order) - max_reasons} other reasons ({rest} rows)")
    return out
