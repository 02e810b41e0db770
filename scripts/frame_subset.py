"""A frame subset of a BOP dataset, for scoring on every k-th frame: ``camera.json``, ``models/`` and each scene's
``rgb/``, ``depth/`` and masks linked, ``scene_gt.json``, ``scene_gt_info.json`` and ``scene_camera.json``
restricted to the frames whose id is a multiple of ``every``.

    python scripts/frame_subset.py DATASET OUT EVERY SCENES      # e.g. data/SynthHOPEDynamic sub 10 3,4,5,6,7,8,9
"""

import json
import os
import sys
from pathlib import Path


def main() -> None:
    src, dst, every = Path(sys.argv[1]).resolve(), Path(sys.argv[2]), int(sys.argv[3])
    scenes = [int(s) for s in sys.argv[4].split(",")]
    dst.mkdir(parents=True, exist_ok=True)
    for f in ("camera.json", "models"):
        if not (dst / f).exists():
            os.symlink(src / f, dst / f)
    for s in scenes:
        sd, dd = src / "test" / f"{s:06d}", dst / "test" / f"{s:06d}"
        dd.mkdir(parents=True, exist_ok=True)
        for sub in ("rgb", "depth", "mask", "mask_visib"):
            if not (dd / sub).exists():
                os.symlink(sd / sub, dd / sub)
        for j in ("scene_camera.json", "scene_gt.json", "scene_gt_info.json"):
            d = json.loads((sd / j).read_text())
            (dd / j).write_text(json.dumps({k: v for k, v in d.items() if int(k) % every == 0}))


if __name__ == "__main__":
    main()
