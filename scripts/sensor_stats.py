"""What the imperfect camera does to the depth: a dataset made with ``scene.sensor`` against the same config without
it (same seed, so the same scenes): share of depth pixels lost to holes, and the depth error's standard deviation
per distance band.

    python scripts/sensor_stats.py CLEAN_DATASET NOISY_DATASET [--scene 0] [--every 10]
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
    ap.add_argument("--scene", type=int, default=0)
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args()
    from posebop.images import read_depth
    from posebop.scene import read_scene_camera

    sc = f"test/{args.scene:06d}"
    cams = read_scene_camera(args.clean / sc / "scene_camera.json")
    holes, err = [], {b: [] for b in BANDS}
    for im in sorted(cams)[::args.every]:
        c = read_depth(args.clean / sc / f"depth/{im:06d}.png", cams[im].depth_scale)
        n = read_depth(args.noisy / sc / f"depth/{im:06d}.png", cams[im].depth_scale)
        valid = c > 0
        holes.append(float(np.mean(n[valid] == 0)))
        ok = valid & (n > 0)
        for lo, hi in BANDS:
            m = ok & (c >= lo) & (c < hi)
            if m.sum() > 100:
                err[(lo, hi)].append(float(np.std(n[m] - c[m])))
    print(f"{len(holes)} frames of scene {args.scene}: holes {100 * np.mean(holes):.1f} % of the depth pixels "
          f"(per frame {100 * min(holes):.1f}-{100 * max(holes):.1f} %)")
    for (lo, hi), v in err.items():
        if v:
            print(f"  depth {lo:.1f}-{hi:.1f} m: error std {1000 * np.median(v):.2f} mm (median over frames)")


if __name__ == "__main__":
    main()
