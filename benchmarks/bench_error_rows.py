"""What a scoring pass spends per error row: the process CPU inside each metric's error computation and inside
the depth renders, in one process, and how many distinct estimates a set of results files holds.

Run: ``LP_NUM_THREADS=0 PYTHONPATH=. .venv/bin/python benchmarks/bench_error_rows.py DATASET --scenes 3
[--count-scenes 3-9] FILE.csv ...``. The scores are the evaluator's own (the timing wraps the real calls); the
count (``--count-scenes``) reads the CSVs only: estimates with a visible GT instance of their object in their
image, distinct by (scene, image, object, pose), an upper bound of the error rows a pass computes there.
"""

from __future__ import annotations

import argparse
import csv
import time
from collections import defaultdict
from pathlib import Path

import poseeval.scoring as scoring
from posebop.layout import DatasetLayout
from posebop.scene import read_scene_gt, read_scene_gt_info
from posecore.cli import parse_scene_list
from poseeval.scoring import EvalSettings, evaluate
from poserender.alone import ModelDepthRenderer

_CPU: dict[str, float] = defaultdict(float)
_CALLS: dict[str, int] = defaultdict(int)


def _timed(name_of, fn):
    def wrapper(*args, **kwargs):
        t = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            name = name_of(args)
            _CPU[name] += time.process_time() - t
            _CALLS[name] += 1
    return wrapper


def distinct_estimates(dataset: Path, scenes: list[int], files: list[Path]) -> tuple[int, int]:
    """(rows with a visible GT instance of their object in their image, distinct such estimates)."""
    lay = DatasetLayout(dataset)
    visible: dict[tuple[int, int], set[int]] = {}
    for s in scenes:
        gt = read_scene_gt(lay.scene_file(s, "scene_gt.json"))
        info = read_scene_gt_info(lay.scene_file(s, "scene_gt_info.json"))
        for im, insts in gt.items():
            visible[(s, im)] = {g.obj_id for g, i in zip(insts, info[im], strict=True) if i.visib_fract >= 0.05}
    keys, rows = set(), 0
    for f in files:
        with open(f, newline="") as fh:
            for r in csv.DictReader(fh):
                s, im, o = int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"])
                if o in visible.get((s, im), ()):
                    rows += 1
                    keys.add((s, im, o, r["R"], r["t"]))
    return rows, len(keys)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset", type=Path)
    p.add_argument("files", type=Path, nargs="+", help="BOP results CSVs, scored together in one pass")
    p.add_argument("--scenes", default="3", help="scenes to score (e.g. 3 or 3-9)")
    p.add_argument("--count-scenes", default=None, help="scenes to count distinct estimates on (default --scenes)")
    a = p.parse_args()
    scoring.ImageEval.error_row = _timed(lambda args: args[1], scoring.ImageEval.error_row)
    ModelDepthRenderer.render_cropped = _timed(lambda args: "render", ModelDepthRenderer.render_cropped)
    scenes = parse_scene_list(a.scenes)
    settings = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=1)
    t0 = time.process_time()
    evaluate(a.dataset, a.files, settings)
    total = time.process_time() - t0
    print(f"{len(a.files)} files, scenes {a.scenes}: pass {total:.1f} s CPU")
    print("| what | calls | CPU s | ms each |\n|---|---|---|---|")
    for name in sorted(_CPU):
        print(f"| {name} | {_CALLS[name]} | {_CPU[name]:.2f} | {1e3 * _CPU[name] / max(_CALLS[name], 1):.3f} |")
    metrics = [m for m in _CPU if m != "render"]
    rows = max((_CALLS[m] for m in metrics), default=0)
    print(f"error rows {rows}, all metrics {1e3 * sum(_CPU[m] for m in metrics) / max(rows, 1):.2f} ms per row; "
          f"GT renders made {scoring.process_cache().misses}")
    count_scenes = parse_scene_list(a.count_scenes or a.scenes)
    n_rows, n_distinct = distinct_estimates(a.dataset, count_scenes, a.files)
    print(f"scenes {a.count_scenes or a.scenes}: {n_rows} rows with a visible GT of their object, "
          f"{n_distinct} distinct")


if __name__ == "__main__":
    main()
