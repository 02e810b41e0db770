"""Frames of a robot run's video as one figure (results/robot_figures/video_frames.png).

Run: ``PYTHONPATH=. .venv/bin/python scripts/robot_video_frames.py data/robot-demo/video_tracker.mp4 --times 2 9
11 --out results/robot_figures/video_frames.png``. Each frame (hand camera with the estimate red and the tracker
green, external view right) gets a title with its time, enlarged so that the overlays read.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import av
import numpy as np


def frames_at(path: Path, times: list[float]) -> list[tuple[float, np.ndarray]]:
    """The first decoded frame at or after each time (s)."""
    out, want = [], sorted(times)
    with av.open(str(path)) as c:
        for fr in c.decode(video=0):
            t = float(fr.pts * fr.time_base)
            while want and t >= want[0] - 1e-6:
                out.append((t, fr.to_ndarray(format="rgb24")))
                want.pop(0)
            if not want:
                break
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("video", type=Path)
    ap.add_argument("--times", type=float, nargs="+", default=[2.0, 9.0, 11.0])
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = frames_at(args.video, args.times)
    fig, axes = plt.subplots(len(frames), 1, figsize=(10, 4.1 * len(frames)))
    for ax, (t, img) in zip(np.atleast_1d(axes), frames, strict=True):
        ax.imshow(img, interpolation="nearest")
        ax.set_title(f"t = {t:.2f} s: hand camera (estimate red, tracker green) | external view", fontsize=13)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    plt.close(fig)
    print(args.out)


if __name__ == "__main__":
    main()
