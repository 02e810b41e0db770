"""Same-run A/B of the RGB estimator's CPU time per image: this checkout against another one (a baseline).

    python benchmarks/bench_estimate_ab.py DATASET --templates TPL.npz --baseline OTHER_CHECKOUT \
        [--frames 12] [--scene 5] [--rounds 3]

Alternates ``--rounds`` pairs of child processes (baseline, this checkout), each importing its checkout's
packages (``PYTHONPATH``) with this interpreter, estimating the same frames with that checkout's default
settings after one warm-up frame; prints each round's median CPU seconds per image (``time.process_time``: what
a shared machine's load inflates least), the median over rounds and the ratio. One process at a time,
``LP_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

CHILD = r"""
import json, os, sys, time
import numpy as np
from posebop.images import read_rgb
from posebop.layout import DatasetLayout
from posebop.scene import read_camera_json, read_scene_camera
from poseestimate.rgb import RgbEstimator
from poseestimate.templates import load_templates
from poserender.library import load_models

ds, tpl_path, scene, n = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
layout = DatasetLayout(ds)
cam = read_camera_json(layout.camera_json)
ids = sorted(read_scene_camera(layout.scene_file(scene, "scene_camera.json")))
step = max(1, len(ids) // n)
images = [read_rgb(layout.scene_file(scene, f"rgb/{i:06d}.png")) for i in ids[::step][:n]]
tpl = load_templates(tpl_path)
est = RgbEstimator(tpl, load_models(layout.models_dir, tpl.obj_ids.tolist()), cam.K, cam.width, cam.height)
est.estimate(images[0])  # warm-up: first-call allocations are not per-image cost
cpu, dets = [], 0
for im in images:
    c = time.process_time()
    dets += len(est.estimate(im))
    cpu.append(time.process_time() - c)
est.close()
print(json.dumps({"cpu": float(np.median(cpu)), "dets": dets / len(images), "load": os.getloadavg()[0]}))
"""


def _one(checkout: Path, args: argparse.Namespace) -> dict:
    env = dict(os.environ, PYTHONPATH=str(checkout), LP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CHILD, args.dataset, args.templates, str(args.scene),
                          str(args.frames)], env=env, cwd=checkout, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--templates", required=True)
    ap.add_argument("--baseline", required=True, help="the other checkout (its root folder)")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--scene", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    args.dataset, args.templates = str(Path(args.dataset).resolve()), str(Path(args.templates).resolve())
    here, base = Path(__file__).resolve().parents[1], Path(args.baseline).resolve()
    res: dict[str, list[dict]] = {"baseline": [], "this": []}
    print(f"{os.cpu_count()} cores; scene {args.scene}, {args.frames} frames; load average {os.getloadavg()[0]:.1f}")
    for r in range(args.rounds):
        for name, path in (("baseline", base), ("this", here)):
            res[name].append(_one(path, args))
            m = res[name][-1]
            print(f"round {r + 1} {name}: {m['cpu']:.3f} CPU s/image, {m['dets']:.2f} detections/image, "
                  f"load {m['load']:.1f}")
    b, t = (float(np.median([m["cpu"] for m in res[k]])) for k in ("baseline", "this"))
    print(f"median over rounds: baseline {b:.3f}, this {t:.3f} CPU s/image; ratio {b / t:.2f}x")


if __name__ == "__main__":
    main()
