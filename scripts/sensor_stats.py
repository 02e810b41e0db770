"""What the imperfect camera does to the depth: a dataset made with ``scene.sensor`` against the same config without
it (same seed, so the same scenes): share of depth pixels lost to holes, and the depth error's standard deviation
per distance band.

    python scripts/sensor_stats.py CLEAN_DATASET NOISY_DATASET [--scene 0] [--every 10]
    python scripts/sensor_stats.py CLEAN_DATASET NOISY_DATASET --scene 3,4,5,6,7,8,9   # frames of several scenes
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

BANDS = ((0.3, 0.6), (0.6, 0.9), (0.9, 1.2), (1.2, 1.6))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("clean", type=Path)
    ap.add_argument("noisy", type=Path)
    ap.add_argument("--scene", default="0", help="scene id, or comma-separated ids (their frames pooled)")
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args()
    from posebop.images import read_depth
    from posebop.scene import read_scene_camera

    scenes = [int(s) for s in str(args.scene).split(",")]
    holes, err = [], {b: [] for b in BANDS}
    frames = []
    for s in scenes:
        sc = f"test/{s:06d}"
        cams = read_scene_camera(args.clean / sc / "scene_camera.json")
        frames += [(sc, im, cams[im].depth_scale) for im in sorted(cams)[::args.every]]
    for sc, im, scale in frames:
        c = read_depth(args.clean / sc / f"depth/{im:06d}.png", scale)
        n = read_depth(args.noisy / sc / f"depth/{im:06d}.png", scale)
        valid = c > 0
        holes.append(float(np.mean(n[valid] == 0)))
        ok = valid & (n > 0)
        for lo, hi in BANDS:
            m = ok & (c >= lo) & (c < hi)
            if m.sum() > 100:
                err[(lo, hi)].append(float(np.std(n[m] - c[m])))
    which = f"scene {scenes[0]}" if len(scenes) == 1 else f"scenes {','.join(map(str, scenes))}"
    print(f"{len(holes)} frames of {which}: holes {100 * np.mean(holes):.1f} % of the depth pixels "
          f"(per frame {100 * min(holes):.1f}-{100 * max(holes):.1f} %)")
    for (lo, hi), v in err.items():
        if v:
            print(f"  depth {lo:.1f}-{hi:.1f} m: error std {1000 * np.median(v):.2f} mm (median over frames)")


if __name__ == "__main__":
    main()
