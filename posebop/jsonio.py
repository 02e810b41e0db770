"""Deterministic JSON in the layout bop_toolkit writes (one top-level key per line)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np


def _plain(value: Any) -> Any:
    """Convert numpy scalars and arrays to plain Python so that json can write them."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def dumps(data: Any) -> str:
    """Serialise like bop_toolkit's ``save_json``: a dict gets one entry per line, values on one line.

    Keys of a top-level dict keep their insertion order (callers insert image ids in ascending order), so the
    same data always gives the same bytes.
    """
    data = _plain(data)
    if isinstance(data, dict):
        lines = [f"  {json.dumps(str(k))}: {json.dumps(v, separators=(', ', ': '))}" for k, v in data.items()]
        return "{\n" + ",\n".join(lines) + "\n}\n"
    if isinstance(data, list):
        lines = [f"  {json.dumps(v, separators=(', ', ': '))}" for v in data]
        return "[\n" + ",\n".join(lines) + "\n]\n"
    return json.dumps(data) + "\n"


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps(data))
    os.replace(tmp, path)


def read_json(path: Path) -> Any:
    """Read a JSON file; a missing or malformed file raises ``BopFormatError`` naming it."""
    from posebop.errors import BopFormatError

    path = Path(path)
    if not path.is_file():
        raise BopFormatError(f"{path}: file is missing")
    try:
        return json.loads(path.read_bytes().decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise BopFormatError(f"{path}: not UTF-8 text, so not a JSON file ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise BopFormatError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None
