"""The sidecar of a BOP results CSV, ``{csv stem}.sidecar.json``: per CSV row the visible pixel count (and box
and frame time), per scene the frames' timestamps and measured camera poses (docs/formats.md).

``synth measure`` writes it (with a ``sim`` block: what the simulator did); the tracker reads it, and a real
estimator may write one to give the tracker exact pixel counts and camera poses. Row ``i`` is the i-th data line
of the CSV (line ``i + 2`` of the file), malformed lines included.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats import check_version

SIDECAR_FORMAT = "pose-measurements-sidecar"
SIDECAR_VERSION = 1
KNOWN_VERSIONS = (1,)
UNITS = "n_px: visible pixels; bbox: [x, y, w, h] px; t: s; T_wc: camera in world, row-major 4x4, m"


@dataclass(frozen=True)
class Column:
    """A per-row column of the sidecar: ``width`` values per row (None: one), stored as float64 (``as_float``) or
    as the writer's dtype holds them (``as_float`` False: integer boxes stay integers)."""

    width: int | None = None
    as_float: bool = True


# The per-row columns, the one place they are declared (a new column: one line here and a field of Sidecar with
# the same name); n_px is required, the others optional. The order is the order in the file.
COLUMNS: dict[str, Column] = {"n_px": Column(), "bbox": Column(4, as_float=False), "t": Column()}


def sidecar_path(csv_path: Path | str) -> Path:
    """Where the sidecar of a results CSV lives: same folder, ``{stem}.sidecar.json``."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_path.stem + ".sidecar.json")


@dataclass(frozen=True)
class SidecarFrames:
    """The images of one scene: ``im_id`` (k,) int, timestamps ``t`` (k,) in s, measured camera poses in the
    world ``T_wc`` (k, 4, 4) in metres."""

    im_id: np.ndarray
    t: np.ndarray
    T_wc: np.ndarray


@dataclass(frozen=True)
class Sidecar:
    """A sidecar: per CSV row ``n_px`` (N,) visible pixels, optional ``bbox`` (N, 4) ``[x, y, w, h]`` px and
    ``t`` (N,) s; ``frames`` per scene id; ``csv`` the CSV's file name; ``sim`` the simulator's record
    (``synth measure`` only: per row ``gt_id`` and ``error``, ``seed``, ``dataset``, ``profile``)."""

    n_px: np.ndarray
    bbox: np.ndarray | None = None
    t: np.ndarray | None = None
    frames: Mapping[int, SidecarFrames] = field(default_factory=dict)
    csv: str | None = None
    sim: Mapping[str, Any] | None = None
    version: int = SIDECAR_VERSION

    @property
    def rows(self) -> int:
        return len(self.n_px)


def write_sidecar(path: Path, sidecar: Sidecar) -> None:
    """Write ``sidecar`` (atomically: a temporary file renamed into place). Arrays are written as their dtype
    holds them (integer boxes stay integers), so the same data always gives the same bytes."""
    path = Path(path)
    columns: dict[str, list] = {}
    for name, col in COLUMNS.items():
        value = getattr(sidecar, name)
        if value is not None:
            arr = np.asarray(value, dtype=np.float64 if col.as_float else None)
            columns[name] = (arr.reshape(-1, col.width) if col.width else arr).tolist()
    data: dict[str, Any] = {"format": SIDECAR_FORMAT, "version": SIDECAR_VERSION}
    if sidecar.csv is not None:
        data["csv"] = sidecar.csv
    data.update({"rows": sidecar.rows, "units": UNITS, "columns": columns, "frames": {
        str(sid): {"im_id": np.asarray(fr.im_id, dtype=np.int64).tolist(),
                   "t": np.asarray(fr.t, dtype=np.float64).tolist(),
                   "T_wc": np.asarray(fr.T_wc, dtype=np.float64).reshape(-1, 16).tolist()}
        for sid, fr in sidecar.frames.items()}})
    if sidecar.sim is not None:
        data["sim"] = dict(sidecar.sim)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, separators=(",", ":")) + "\n")
    os.replace(tmp, path)


def _column(path: Path, cols: Mapping, name: str, width: int | None = None) -> np.ndarray | None:
    """``columns.{name}`` as a numeric array (n,) or (n, width); None when absent."""
    if name not in cols:
        return None
    try:
        arr = np.asarray(cols[name])
        if arr.dtype.kind not in "iuf" and arr.size:
            raise ValueError("not numbers")
        arr = arr.astype(np.float64) if arr.dtype.kind not in "iu" else arr.astype(np.int64)
        return arr.reshape(-1, width) if width else arr.reshape(-1)
    except (TypeError, ValueError) as exc:
        shape = f"[{', '.join(['number'] * width)}] lists" if width else "numbers"
        raise BopFormatError(f"{path}: 'columns.{name}' must be a list of {shape} ({exc})") from None


def read_sidecar(path: Path, n_rows: int | None = None) -> Sidecar:
    """Read and check a sidecar; ``n_rows``, when given, is the CSV's data line count the columns must match.
    BopFormatError (a ValueError) naming the file and the problem."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BopFormatError(f"{path}: not a readable JSON sidecar ({exc})") from None
    if not isinstance(data, dict):
        raise BopFormatError(f"{path}: a sidecar is a JSON object, not {type(data).__name__}")
    version = check_version(path, data.get("format"), data.get("version"), SIDECAR_FORMAT, KNOWN_VERSIONS,
                            absent_is_v1=False)
    cols = data.get("columns") or {}
    if not isinstance(cols, dict) or "n_px" not in cols:
        raise BopFormatError(f"{path}: 'columns.n_px' is missing")
    values = {}
    for name, col in COLUMNS.items():
        arr = _column(path, cols, name, col.width)
        values[name] = arr.astype(np.float64) if arr is not None and col.as_float else arr
    n = len(values["n_px"])
    if n_rows is not None and n != n_rows:
        raise BopFormatError(f"{path}: {n} rows in the sidecar but {n_rows} data lines in the CSV")
    for name, arr in values.items():
        if arr is not None and len(arr) != n:
            raise BopFormatError(f"{path}: 'columns.{name}' has {len(arr)} entries, 'columns.n_px' {n}")
    frames = {}
    for sid, fr in (data.get("frames") or {}).items():
        try:
            im = np.asarray(fr["im_id"], dtype=np.int64)
            ts = np.asarray(fr["t"], dtype=np.float64)
            T = np.asarray(fr["T_wc"], dtype=np.float64).reshape(-1, 4, 4)
            scene_id = int(sid)
        except (KeyError, TypeError, ValueError) as exc:
            raise BopFormatError(f"{path}: frames of scene {sid}: need im_id, t, T_wc (16 numbers each) "
                                 f"({exc})") from None
        if not (len(im) == len(ts) == len(T)):
            raise BopFormatError(f"{path}: frames of scene {sid}: im_id, t and T_wc differ in length")
        frames[scene_id] = SidecarFrames(im, ts, T)
    sim = data.get("sim")
    return Sidecar(**values, frames=frames, csv=data.get("csv"), sim=sim if isinstance(sim, dict) else None,
                   version=version)
