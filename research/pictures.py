"""The figures of an experiments run: precision-recall fronts with the chosen operating points, overlays and
a video of the first scored scene, and the paper's figure 1."""

from __future__ import annotations

from pathlib import Path

from posebop.results import read_results
from research.operating_point import OperatingPoint, pareto_front
from research.protocol import ExperimentSetup


# ----------------------------------------------------------------------------------------------- pictures
def save_figure(fig, path: Path, dpi: int = 120) -> Path:
    """Write the matplotlib figure ``fig`` as a PNG at ``path`` (its folder made, the layout tightened) and close
    it; returns ``path``."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def figures(tuning: dict, out: Path) -> Path:
    """PR figure of one dataset: the Pareto front of each group's pooled sweep and the chosen operating points."""
    from poseview.overlays import plot_pr_curves

    curves, points = {}, {}
    for group, pts in tuning["sweeps"].items():
        front = pareto_front([OperatingPoint(**p) for p in pts])
        curves[group] = ([p.recall for p in front], [p.precision for p in front])
    for row in tuning["rows"]:
        points[row["label"]] = (row["tuning"]["recall"], row["tuning"]["precision"])
    pf = tuning["per_frame_tune"]
    points["per-frame"] = (pf["recall"], pf["precision"])
    return plot_pr_curves(curves, out, points, title=f"{tuning['dataset']} ({tuning['estimator']}): tuning scenes "
                                                     f"{tuning['tune_scenes']}")


def pictures(setup: ExperimentSetup, tuning: dict, scored: dict, figures_dir: Path, video_dir: Path,
             every: int = 70) -> list[Path]:
    """Overlays (every ``every``-th frame) and a video of the first scored scene (per-frame red, the main model's
    recall-oriented row green), and the figure-1 plot for the scene's first GT instance."""
    from poseview.overlays import angle_series, plot_angle_series, write_scene_overlays

    sid = tuning["test_scenes"][0]
    tag = f"{setup.main_model}-recall"
    tracked = [e for e in read_results(Path(scored["csv"][tag]), strict=False)[0] if e.scene_id == sid]
    per_frame = [e for e in read_results(setup.detections[0], strict=False)[0] if e.scene_id == sid]
    files = write_scene_overlays(setup.dataset, sid, per_frame, tracked, video_dir, every=every)
    figures_dir.mkdir(parents=True, exist_ok=True)
    kept = []
    for f in files:
        if f.suffix == ".png":
            target = figures_dir / f"{setup.name}_overlay_{f.name}"
            f.replace(target)
            kept.append(target)
    series = [angle_series(setup.dataset, sid, 0, per_frame, "per-frame estimates"),
              angle_series(setup.dataset, sid, 0, tracked, f"{setup.main_model} (recall)")]
    kept.append(plot_angle_series(series, figures_dir / f"{setup.name}_figure1.png",
                                  title=f"{setup.name} scene {sid}, GT instance 0: angle to its first-frame pose"))
    return kept + [f for f in files if f.suffix == ".mp4"]
