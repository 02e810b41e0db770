"""Which files of two BOP datasets are byte-identical, per kind of file: e.g. a dataset made with ``scene.sensor``
against the same config without it (same seed), where only the images the sensor touches should differ.
``scene_extra.h5`` files that differ in bytes are compared array by array and attribute by attribute too.

    python scripts/dataset_diff.py CLEAN_DATASET NOISY_DATASET
"""

from __future__ import annotations

import hashlib
import sys
from collections import defaultdict
from pathlib import Path


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _h5_diff(a: Path, b: Path) -> tuple[list[str], list[str]]:
    """Names of the arrays and of the attributes that differ between two HDF5 files."""
    import h5py
    import numpy as np

    def arrays(f) -> dict:
        out = {}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        return out

    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        xa, xb = arrays(fa), arrays(fb)
        arr = sorted(k for k in set(xa) | set(xb) if k not in xa or k not in xb or not np.array_equal(xa[k], xb[k]))
        att = sorted(k for k in set(fa.attrs) | set(fb.attrs)
                     if k not in fa.attrs or k not in fb.attrs or not np.array_equal(fa.attrs[k], fb.attrs[k]))
    return arr, att


def _kind(rel: Path) -> str:
    parts = rel.parts
    if parts[0] == "test" and len(parts) > 3:
        return parts[2]  # rgb, depth, mask, mask_visib
    return parts[-1] if parts[0] == "test" else parts[0]


def main() -> None:
    clean, other = Path(sys.argv[1]), Path(sys.argv[2])
    stat: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0])  # identical, differ, absent from the first
    h5: dict[tuple[tuple[str, ...], tuple[str, ...]], int] = defaultdict(int)
    files = [p for p in sorted(other.rglob("*")) if p.is_file()]
    for p in files:
        rel = p.relative_to(other)
        q = clean / rel
        k = _kind(rel)
        if not q.is_file():
            stat[k][2] += 1
        elif _digest(p) == _digest(q):
            stat[k][0] += 1
        else:
            stat[k][1] += 1
            if p.suffix == ".h5":
                arr, att = _h5_diff(q, p)
                h5[(tuple(arr), tuple(att))] += 1
    n_first = sum(1 for p in clean.rglob("*") if p.is_file())
    print(f"{clean}: {n_first} files; {other}: {len(files)} files")
    for k, (same, diff, absent) in sorted(stat.items()):
        print(f"  {k}: {same} identical, {diff} differ" + (f", {absent} absent from the first" if absent else ""))
    for (arr, att), n in sorted(h5.items()):
        print(f"  .h5 files that differ ({n}): arrays {', '.join(arr) or 'none'}; "
              f"attributes {', '.join(att) or 'none'}")


if __name__ == "__main__":
    main()
