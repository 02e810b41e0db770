"""Digest of a tiny generated dataset, to show that a change to the generator keeps every byte.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/digest_generated.py OUT`` (OUT: an empty folder). Generates 2
scenes x 12 frames of synth_hope_static and of synth_hope_dynamic (one process, ``LP_NUM_THREADS=1``) and prints
the SHA-256 over every file's relative path and bytes; run it on two source trees (``PYTHONPATH=TREE``) and
compare the digests.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")


def main() -> None:
    from synth.bundled import bundled_config
    from synth.config import load_config
    from synth.generate import generate_dataset

    out = Path(sys.argv[1])
    for name in ("synth_hope_static", "synth_hope_dynamic"):
        cfg = load_config(bundled_config(name), ["scene.frames=12", "scenes=2"])
        t = time.perf_counter()
        generate_dataset(cfg, out / name, workers=1, progress=False)
        print(f"{name}: {time.perf_counter() - t:.1f} s")
    h = hashlib.sha256()
    files = [p for p in sorted(out.rglob("*")) if p.is_file()]
    for p in files:
        h.update(str(p.relative_to(out)).encode())
        h.update(p.read_bytes())
    print(f"{len(files)} files, sha256 {h.hexdigest()}")


if __name__ == "__main__":
    main()
