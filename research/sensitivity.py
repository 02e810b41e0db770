"""What decides the tracker's gain on a dataset: the simulated estimator's error persistence and the motion model.

For each estimator-profile variant (overrides of the bundled ``cosypose`` profile) this measures the tuning
scenes, runs each tracker variant (changes to a preset), sweeps the output thresholds and applies the paper's
rule, and prints one Markdown row per (profile, tracker) pair: per-frame recall / precision, the recall- and
precision-oriented points and the Pareto front's precision at per-frame recall. Results go to ``--out`` as JSON.

    .venv/bin/python research/sensitivity.py data/SynthHOPEDynamic --scenes 0-2 --out results/sensitivity.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# Profile variants: how long errors persist. The bundled profile: noise AR(1) 0.9 per frame, misses in stretches
# (latent AR(1) 0.8), gross errors and wrong labels lasting 8-15 frames on average.
PROFILES: dict[str, list[str]] = {
    "bundled profile": [],
    "errors decorrelate with the view (view_deg 5)": ["temporal.view_deg=5"],
    "independent noise": ["noise.correlation=0"],
    "one-frame gross errors": ["gross.flip.mean_frames=1", "gross.depth.mean_frames=1",
                               "gross.confusion.mean_frames=1", "false_positives.wrong_label.mean_frames=1"],
    "everything independent": ["noise.correlation=0", "detection.correlation=0", "gross.flip.mean_frames=1",
                               "gross.depth.mean_frames=1", "gross.confusion.mean_frames=1",
                               "false_positives.wrong_label.mean_frames=1"],
}
TRACKERS: dict[str, tuple[str, dict]] = {
    "authors' constant velocity (0.1 / 1, gate 10 deg)": ("authors-const-velocity-recall", {}),
    "constant velocity 2 / 5, gate 30 deg": ("authors-const-velocity-recall", {
        "motion": {"accel_noise_t": 2.0, "accel_noise_r": 5.0}, "association": {"gate_r_deg": 30.0}}),
}


def main() -> int:
    from posebop.layout import DatasetLayout
    from posebop.models import read_models_info
    from posebop.results import read_results
    from posecore.cli import add_scenes_option
    from research.operating_point import choose, pareto_front
    from research.protocol import apply_changes
    from research.sweep import TrackOutputs, recall_precision, sweep
    from synth.api import load_profile, measure_dataset
    from tracker.config import load_preset
    from tracker.offline import run_dataset

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", type=Path)
    add_scenes_option(ap, default=[0, 1, 2], default_text="0-2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    layout = DatasetLayout(args.dataset)
    radius = {i: m.bounding_sphere_radius for i, m in read_models_info(layout.models_dir / "models_info.json").items()}
    rows = []
    print("| estimator profile | tracker | per-frame R / P | recall-oriented R / P | precision-oriented R / P | "
          "front P at per-frame R |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for pname, overrides in PROFILES.items():
            meas = Path(tmp) / f"p{len(rows)}"
            measure_dataset(args.dataset, load_profile("cosypose", overrides), meas, seed=args.seed,
                            scene_ids=args.scenes, progress=False)
            csv = next(meas.glob("*.csv"))
            pf = recall_precision(args.dataset, [("pf", read_results(csv, strict=False)[0])], args.scenes,
                                  args.workers)[0]
            for tname, (preset, change) in TRACKERS.items():
                out = Path(tmp) / f"t{len(rows)}_{args.dataset.name}-test.csv"
                run_dataset(args.dataset, csv, apply_changes(load_preset(preset), change), out, scene_ids=args.scenes)
                pts = sweep(args.dataset, TrackOutputs.from_h5(out.with_suffix(".h5")), radius, args.scenes,
                            args.workers)
                ch = choose(pts, pf)
                front = [p for p in pareto_front(pts) if p.recall >= pf[0]]
                at_pf = max((p.precision for p in front), default=float("nan"))
                rows.append({"profile": pname, "overrides": overrides, "tracker": tname, "change": change,
                             "per_frame": pf, "recall_oriented": [ch["recall"].recall, ch["recall"].precision],
                             "precision_oriented": [ch["precision"].recall, ch["precision"].precision],
                             "front_precision_at_per_frame_recall": at_pf})
                print(f"| {pname} | {tname} | {pf[0]:.3f} / {pf[1]:.3f} | {ch['recall'].recall:.3f} / "
                      f"{ch['recall'].precision:.3f} | {ch['precision'].recall:.3f} / {ch['precision'].precision:.3f}"
                      f" | {at_pf:.3f} |", flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"dataset": str(args.dataset), "scenes": args.scenes, "seed": args.seed,
                                        "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
