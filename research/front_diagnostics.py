"""Two diagnostics behind the authors-oracle findings (results/authors_oracle_findings.md).

``births RUN.h5``: why tracks start beside an established one. At each track's first frame, the nearest live
same-label track with at least 5 measurements, and whether the new track's first state lay within its gates
(translation ``--gate-t`` m, rotation ``--gate-deg``) and whether that track was measured in the frame.

``credit DATASET SCENES CSV...``: the accuracy of the matched outputs of results files. Per metric (MSSD,
MSPD), from the evaluator's counts per threshold: the share of outputs matched at its loosest threshold, the
mean credit of those (the fraction of thresholds they pass), and the split of the false share (1 - that
metric's precision) into wrong outputs (matched at no threshold) and partial credit on matched ones.

    .venv/bin/python -m research.front_diagnostics births RUN.h5
    .venv/bin/python -m research.front_diagnostics credit DATASET 3,4,5,6,7,8,9 A.csv B.csv
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np


def births(run: Path, gate_t: float = 0.1, gate_deg: float = 10.0, established: int = 5) -> tuple[Counter, list]:
    """(counts of each kind of track birth, rotation angles (deg) of the births outside the rotation gate only)."""
    from posebop.formats.tracks import iter_scenes
    from posecore.geometry import relative_rotation_angle

    kinds: Counter = Counter()
    angles: list[float] = []
    for scene in iter_scenes(Path(run)):
        trs = list(scene.tracks.values())
        at = {tr.track_id: {int(im): j for j, im in enumerate(tr.im_id)} for tr in trs}
        for tr in trs:
            im0, best = int(tr.im_id[0]), None
            for o in trs:
                j = at[o.track_id].get(im0)
                if o is tr or o.obj_id != tr.obj_id or j is None or o.t[0] >= tr.t[0]:
                    continue
                if int(np.sum(o.measured[:j])) < established:
                    continue
                d = float(np.linalg.norm(o.T_wo[j, :3, 3] - tr.T_wo[0, :3, 3]))
                a = float(np.degrees(relative_rotation_angle(o.T_wo[j, :3, :3], tr.T_wo[0, :3, :3])))
                if best is None or d < best[0]:
                    best = (d, a, bool(o.measured[j]))
            if best is None:
                kinds["no established same-label track alive"] += 1
                continue
            d, a, here = best
            where = ("within both gates" if d <= gate_t and a <= gate_deg else
                     "outside the rotation gate only" if d <= gate_t else "outside the translation gate")
            kinds[f"{where}, the established track {'measured' if here else 'not measured'} in that frame"] += 1
            if d <= gate_t and a > gate_deg:
                angles.append(a)
    return kinds, angles


def credit(dataset: Path, scenes: list[int], csvs: list[Path]) -> list[dict]:
    """Per results file: AR, precision and per metric (matched share, mean credit, wrong, partial)."""
    from poseeval.scoring import EvalSettings, evaluate

    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=1)
    out = []
    for path, res in zip(csvs, evaluate(Path(dataset), csvs, st), strict=True):
        s = res.summary()
        row = {"file": Path(path).name, "AR": s["AR"], "precision": s["precision"]}
        for m in ("mssd", "mspd"):
            prec = np.asarray(s["curves"][m]["precision"])
            matched = float(prec.max())
            row[m] = {"matched": matched, "credit": float(prec.mean()) / matched if matched else None,
                      "wrong": 1.0 - matched, "partial": matched - float(prec.mean())}
        out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    b = sub.add_parser("births")
    b.add_argument("run", type=Path)
    b.add_argument("--gate-t", type=float, default=0.1)
    b.add_argument("--gate-deg", type=float, default=10.0)
    c = sub.add_parser("credit")
    c.add_argument("dataset", type=Path)
    c.add_argument("scenes", help="comma-separated scene ids")
    c.add_argument("csvs", type=Path, nargs="+")
    args = ap.parse_args(argv)
    if args.what == "births":
        kinds, angles = births(args.run, args.gate_t, args.gate_deg)
        print(f"{sum(kinds.values())} tracks")
        for k, n in kinds.most_common():
            print(f"{n:6d}  {k}")
        if angles:
            print(f"outside the rotation gate only: median angle {np.median(angles):.0f} deg, "
                  f"share over 150 deg {np.mean(np.asarray(angles) > 150):.2f}")
        return 0
    for r in credit(args.dataset, [int(x) for x in args.scenes.split(",")], args.csvs):
        cells = [f"{m}: matched {v['matched']:.3f}, credit {v['credit']:.3f}, wrong {v['wrong']:.3f}, partial "
                 f"{v['partial']:.3f}" for m, v in ((m, r[m]) for m in ("mssd", "mspd"))]
        print(f"{r['file']}: AR {r['AR']:.3f}, precision {r['precision']:.3f} | " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
