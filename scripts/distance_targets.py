"""Per-distance scoring: for each band of camera distance (z of the GT pose), a copy of a dataset (scenes and
models linked) whose ``test_targets_bop19.json`` lists the image-object pairs with a visible instance
(visib_fract >= 0.05) in the band, with the number of such instances; ``tracker eval BAND_DIR CSV --targets bop19``
then scores that band.

    python scripts/distance_targets.py DATASET OUT EDGES          # e.g. sub bands 0.5,0.9,1.0,1.1,1.6
"""

import json
import os
import sys
from pathlib import Path


def main() -> None:
    from posebop.scene import read_scene_gt, read_scene_gt_info

    src, out = Path(sys.argv[1]), Path(sys.argv[2])
    edges = [float(x) for x in sys.argv[3].split(",")]
    for lo, hi in zip(edges[:-1], edges[1:], strict=False):
        d = out / f"{src.name}_{lo:.2f}-{hi:.2f}"
        (d / "test").mkdir(parents=True, exist_ok=True)
        for f in ("camera.json", "models"):
            if not (d / f).exists():
                os.symlink((src / f).resolve(), d / f)
        targets = []
        for sd in sorted((src / "test").iterdir()):
            if not (d / "test" / sd.name).exists():
                os.symlink(sd.resolve(), d / "test" / sd.name)
            gt, info = read_scene_gt(sd / "scene_gt.json"), read_scene_gt_info(sd / "scene_gt_info.json")
            for im in sorted(gt):
                cnt: dict[int, int] = {}
                for g, i in zip(gt[im], info[im], strict=True):
                    if i.visib_fract >= 0.05 and lo <= g.T_co[2, 3] < hi:
                        cnt[g.obj_id] = cnt.get(g.obj_id, 0) + 1
                targets += [{"scene_id": int(sd.name), "im_id": im, "obj_id": o, "inst_count": n}
                            for o, n in sorted(cnt.items())]
        (d / "test_targets_bop19.json").write_text(json.dumps(targets))
        print(f"{d}: {len(targets)} image-object targets")


if __name__ == "__main__":
    main()
