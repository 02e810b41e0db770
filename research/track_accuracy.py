"""How accurate are a tracker run's states, compared with the per-frame estimates it was fed?

A state or estimate is "close" when it lies within ``--max-t`` metres and ``--max-deg`` degrees of a GT instance
of its label in that image (no symmetry handling: a rough, metric-free view). Prints the close fraction of the
per-frame estimates and of the tracker's states: measured in their own frame vs extrapolated, by the number of
measurements the track had so far, and for the states with the smallest rotation-covariance volumes.

    .venv/bin/python research/track_accuracy.py DATASET DETECTIONS.csv RUN.h5 --scenes 0-2
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:

    from posebop.formats.tracks import read_tracks
    from posebop.layout import DatasetLayout
    from posebop.results import read_results
    from posebop.scene import read_scene_camera, read_scene_gt
    from posecore.cli import add_scenes_option
    from posecore.geometry import relative_rotation_angle
    from tracker.covariance import ellipsoid_volumes

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("detections", type=Path)
    ap.add_argument("run", type=Path, help="HDF5 written by `tracker run` / run_dataset")
    add_scenes_option(ap, default=[0, 1, 2], default_text="0-2")
    ap.add_argument("--max-t", type=float, default=0.02)
    ap.add_argument("--max-deg", type=float, default=15.0)
    args = ap.parse_args()
    layout = DatasetLayout(args.dataset)

    def close(T: np.ndarray, gts: list, obj: int) -> bool:
        best = None
        for o, G in gts:
            if o == obj:
                d = float(np.linalg.norm(T[:3, 3] - G[:3, 3]))
                if best is None or d < best[0]:
                    best = (d, math.degrees(relative_rotation_angle(T[:3, :3], G[:3, :3])))
        return best is not None and best[0] < args.max_t and best[1] < args.max_deg

    raw, states = [], []
    estimates, _ = read_results(args.detections, strict=False)
    run = read_tracks(args.run, args.scenes)
    for sid in args.scenes:
        files = layout.scene(sid)
        gt = read_scene_gt(files.scene_gt)
        cams = read_scene_camera(files.scene_camera)
        world = {im: [(g.obj_id, np.linalg.inv(cams[im].T_cw) @ g.T_co) for g in gs] for im, gs in gt.items()}
        raw += [close(np.linalg.inv(cams[e.im_id].T_cw) @ e.T_co, world[e.im_id], e.obj_id)
                for e in estimates if e.scene_id == sid]
        for tr in run.scenes[sid].tracks.values():
            n_meas = np.cumsum(tr.measured)
            for k, (im, T, cov) in enumerate(zip(tr.im_id, tr.T_wo, tr.cov, strict=True)):
                states.append((close(T, world[int(im)], tr.obj_id), bool(tr.measured[k]), ellipsoid_volumes(cov)[1],
                               int(n_meas[k])))
    good = np.array([s[0] for s in states])
    meas = np.array([s[1] for s in states])
    vol_r = np.array([s[2] for s in states])
    n_meas = np.array([s[3] for s in states])
    print(f"per-frame estimates: {len(raw)}, close {np.mean(raw):.3f}")
    print(f"tracker states: {len(good)}, close {good.mean():.3f}; measured {meas.sum()} close {good[meas].mean():.3f}; "
          f"extrapolated {(~meas).sum()} close {good[~meas].mean():.3f}")
    for lo, hi in ((1, 1), (2, 2), (3, 5), (6, 15), (16, None)):
        sel = meas & (n_meas >= lo) & (n_meas <= (hi or n_meas.max()))
        print(f"  measured states of tracks with {lo}{'-' + str(hi) if hi and hi != lo else ('+' if not hi else '')}"
              f" measurements so far: {sel.sum()}, close {good[sel].mean():.3f}")
    for q in (10, 30, 50):
        sel = vol_r <= np.percentile(vol_r, q)
        print(f"  smallest {q} % rotation volumes: {sel.sum()} states, close {good[sel].mean():.3f} "
              f"({meas[sel].mean():.2f} measured)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
