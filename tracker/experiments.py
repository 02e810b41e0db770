"""The paper's experiments on generated data: the main table, precision-recall sweeps with operating points
chosen on held-out scenes, the covariance-model ablation, and the pictures.

Protocol (the paper's, made explicit):
- each motion model is run once per dataset; its stored per-frame track covariances are re-thresholded for
  every operating point (validity and duplicate suppression re-applied, no re-optimisation);
- operating points are chosen on the first ``n_tune`` scenes by the paper's rule: recall-oriented = the highest
  recall with precision at least the per-frame estimates' precision; precision-oriented = the highest precision
  with recall at least the per-frame recall; rows are then scored on the remaining scenes;
- scores: BOP AR (mean of VSD, MSSD, MSPD recalls) and precision with the same errors and thresholds,
  visib_fract >= 0.05, every frame.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bop.models import read_models_info
from bop.results import Estimate, read_results
from tracker.config import TrackerConfig, load_preset
from tracker.covariance import ellipsoid_volumes
from tracker.output import suppress

# Covariance-volume thresholds swept (sqrt(det) of the 3x3 blocks): a static object tracked for 1 s reaches
# ~1e-10 m^3 and ~1e-7 rad^3, a fresh track ~1e-6 m^3 and ~1e-3 rad^3.
TAU_T_GRID = tuple(float(x) for x in np.logspace(-10.5, -3.5, 9))  # m^3
TAU_R_GRID = tuple(float(x) for x in np.logspace(-8.0, -1.0, 9))  # rad^3


@dataclass(frozen=True)
class OperatingPoint:
    tau_t: float
    tau_r: float
    recall: float
    precision: float


@dataclass
class TrackOutputs:
    """Every track state of a run, per scene: enough to re-apply any output thresholds.

    ``frames[(scene_id, im_id)]`` = (T_co (n,4,4) in the frame's camera, obj_ids (n,), world positions (n,3),
    vol_t (n,), vol_r (n,)). Estimates of every operating point share these arrays.
    """

    frames: dict[tuple[int, int], tuple] = field(default_factory=dict)

    @classmethod
    def from_h5(cls, path: Path, scene_ids: Sequence[int] | None = None) -> TrackOutputs:
        import h5py

        out = cls()
        with h5py.File(path, "r") as h5:
            for name, g in h5.items():
                if not name.startswith("scene_"):
                    continue
                sid = int(name.split("_")[1])
                if scene_ids is not None and sid not in scene_ids:
                    continue
                cam_T = {int(i): T for i, T in zip(g["camera/im_id"][:], g["camera/T_wc"][:], strict=True)}
                per_im: dict[int, list] = {}
                for tname, tg in g.items():
                    if not tname.startswith("track_"):
                        continue
                    obj = int(tg.attrs["obj_id"])
                    covs = tg["cov"][:]
                    for im, T, cov in zip(tg["im_id"][:], tg["T_wo"][:], covs, strict=True):
                        vt, vr = ellipsoid_volumes(cov)
                        per_im.setdefault(int(im), []).append((obj, T, vt, vr))
                for im, rows in per_im.items():
                    T_wo = np.stack([r[1] for r in rows])
                    T_co = np.einsum("ij,njk->nik", np.linalg.inv(cam_T[im]), T_wo)
                    out.frames[(sid, im)] = (T_co, np.array([r[0] for r in rows]), T_wo[:, :3, 3].copy(),
                                             np.array([r[2] for r in rows]), np.array([r[3] for r in rows]))
        return out

    def estimates(self, tau_t: float, tau_r: float, radius: dict[int, float], suppress_scale: float = 1.0
                  ) -> list[Estimate]:
        """The tracker's output at thresholds (tau_t, tau_r): confident tracks, same-label duplicates
        suppressed, scored as the tracker scores them."""
        out = []
        for (sid, im), (T_co, obj, pos, vt, vr) in self.frames.items():
            conf = (vt < tau_t) & (vr < tau_r)
            if not conf.any():
                continue
            scores = 1.0 / (1.0 + vt / tau_t + vr / tau_r)  # tracker.output.confidence_score, vectorised
            keep = suppress(obj, pos, scores, conf, radius, suppress_scale)
            for i in np.nonzero(keep)[0]:
                out.append(Estimate(sid, im, int(obj[i]), float(scores[i]), T_co[i], -1.0))
        return out


def _score(dataset: Path, named: Sequence[tuple[str, Sequence[Estimate]]], scene_ids: Sequence[int],
           workers: int) -> dict[str, tuple[float, float]]:
    """(recall, precision) per named estimate set, one evaluation pass (shared renders and error cache)."""
    from tracker.eval.scoring import EvalSettings, evaluate

    settings = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scene_ids), workers=workers)
    results = evaluate(Path(dataset), list(named), settings)
    return {r.name: (r.summary()["AR"], r.summary()["AP"]) for r in results}


def sweep(dataset: Path, outputs: TrackOutputs, radius: dict[int, float], scene_ids: Sequence[int],
          workers: int = 2, tau_t_grid: Sequence[float] = TAU_T_GRID, tau_r_grid: Sequence[float] = TAU_R_GRID,
          ) -> list[OperatingPoint]:
    """Recall and precision on ``scene_ids`` at every (tau_t, tau_r) of the grid."""
    sub = TrackOutputs({k: v for k, v in outputs.frames.items() if k[0] in scene_ids})
    named, keys = [], []
    for tt in tau_t_grid:
        for tr in tau_r_grid:
            name = f"t{tt:.3e}r{tr:.3e}"
            named.append((name, sub.estimates(tt, tr, radius)))
            keys.append((name, tt, tr))
    scores = _score(dataset, named, scene_ids, workers)
    return [OperatingPoint(tt, tr, *scores[name]) for name, tt, tr in keys]


def pareto_front(points: Sequence[OperatingPoint]) -> list[OperatingPoint]:
    """Points not dominated in (recall, precision), sorted by recall."""
    front = [p for p in points if not any((q.recall >= p.recall and q.precision > p.precision)
                                          or (q.recall > p.recall and q.precision >= p.precision) for q in points)]
    return sorted(front, key=lambda p: p.recall)


def choose(points: Sequence[OperatingPoint], per_frame: tuple[float, float]) -> dict[str, OperatingPoint]:
    """The paper's rule: recall-oriented = max recall with precision >= per-frame precision; precision-oriented
    = max precision with recall >= per-frame recall. Falls back to the closest point when none qualifies."""
    r0, p0 = per_frame
    rec = [p for p in points if p.precision >= p0]
    pre = [p for p in points if p.recall >= r0]
    out = {
        "recall": max(rec, key=lambda p: (p.recall, p.precision)) if rec else max(points, key=lambda p: p.precision),
        "precision": max(pre, key=lambda p: (p.precision, p.recall)) if pre else max(points, key=lambda p: p.recall),
    }
    return out


def with_output(cfg: TrackerConfig, tau_t: float, tau_r: float) -> TrackerConfig:
    return dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, tau_t=tau_t, tau_r=tau_r))


@dataclass
class ExperimentSetup:
    """Inputs of one dataset's experiments."""

    name: str
    dataset: Path
    detections: Path
    motion_presets: tuple[str, ...]
    short_horizon: TrackerConfig
    n_tune: int = 3


def _run_tracker(setup: ExperimentSetup, cfg: TrackerConfig, out_dir: Path, tag: str, log: Callable) -> Path:
    from tracker.offline import run_dataset

    out_dir.mkdir(parents=True, exist_ok=True)
    csv = out_dir / f"{tag}_{setup.name}-test.csv"
    t0 = time.perf_counter()
    summary = run_dataset(setup.dataset, setup.detections, cfg, csv)
    upd = np.asarray(summary.update_times) * 1e3
    log(f"  {tag}: {summary.frames} frames tracked in {time.perf_counter() - t0:.1f} s "
        f"(update median {np.median(upd):.2f} ms, p99 {np.percentile(upd, 99):.2f} ms)")
    return csv.with_suffix(".h5")


def _protocol(setup: ExperimentSetup, workers: int):
    """(tuning scenes, scored scenes, bounding-sphere radius per object, per-frame estimates, per-frame
    (recall, precision) on the tuning scenes)."""
    from bop.layout import DatasetLayout

    layout = DatasetLayout(setup.dataset)
    scenes = layout.scene_ids()
    tune, test = scenes[:setup.n_tune], scenes[setup.n_tune:] or scenes[:setup.n_tune]
    infos = read_models_info(layout.models_dir / "models_info.json")
    radius = {i: m.bounding_sphere_radius for i, m in infos.items()}
    per_frame, _ = read_results(setup.detections, strict=False)
    pf_tune = _score(setup.dataset, [("per-frame", per_frame)], tune, workers)["per-frame"]
    return tune, test, radius, per_frame, pf_tune


def run_dataset_experiments(setup: ExperimentSetup, out_dir: Path, workers: int = 2,
                            log: Callable[[str], None] = print) -> dict:
    """Tune on the first ``n_tune`` scenes, score the rest: per-frame, short-horizon and each motion model at
    its recall- and precision-oriented operating points; the full sweeps are kept for the PR figure."""
    tune, test, radius, per_frame, pf_tune = _protocol(setup, workers)
    log(f"{setup.name}: tuning on scenes {tune}, scoring on {test}")
    log(f"  per-frame on the tuning scenes: recall {pf_tune[0]:.3f} precision {pf_tune[1]:.3f}")
    rows: list[tuple[str, list[Estimate]]] = [("per-frame", per_frame)]
    result: dict = {"dataset": setup.name, "tune_scenes": tune, "test_scenes": test, "sweeps": {}, "chosen": {},
                    "per_frame_tune": {"recall": pf_tune[0], "precision": pf_tune[1]}, "runs": {}}
    runs = [(p, load_preset(p)) for p in setup.motion_presets] + [("short-horizon", setup.short_horizon)]
    for tag, cfg in runs:
        h5 = _run_tracker(setup, cfg, out_dir / "runs", tag, log)
        result["runs"][tag] = str(h5)
        outputs = TrackOutputs.from_h5(h5)
        points = sweep(setup.dataset, outputs, radius, tune, workers)
        chosen = choose(points, pf_tune)
        result["sweeps"][tag] = [dataclasses.asdict(p) for p in points]
        result["chosen"][tag] = {k: dataclasses.asdict(v) for k, v in chosen.items()}
        kinds = ("recall",) if tag == "short-horizon" else ("recall", "precision")
        for kind in kinds:
            op = chosen[kind]
            log(f"  {tag} {kind}-oriented: tau_t {op.tau_t:.2e} tau_r {op.tau_r:.2e} (tuning: recall "
                f"{op.recall:.3f} precision {op.precision:.3f})")
            label = tag if tag == "short-horizon" else f"{tag.rsplit('-', 1)[0]} ({kind})"
            rows.append((label, outputs.estimates(op.tau_t, op.tau_r, radius)))
    scores = _score(setup.dataset, rows, test, workers)
    result["table"] = {name: {"recall": r, "precision": p} for name, (r, p) in scores.items()}
    return result


def markdown_table(results: Sequence[dict]) -> str:
    """The paper's main table: rows = methods, columns = recall / precision per dataset."""
    names: list[str] = []
    for r in results:
        for n in r["table"]:
            if n not in names:
                names.append(n)
    head = "| method | " + " | ".join(f"{r['dataset']} recall | {r['dataset']} precision" for r in results) + " |"
    sep = "|---|" + "---|---|" * len(results)
    lines = [head, sep]
    for n in names:
        cells = []
        for r in results:
            v = r["table"].get(n)
            cells += [f"{v['recall']:.3f}", f"{v['precision']:.3f}"] if v else ["-", "-"]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_results(results: Sequence[dict], out_dir: Path, commands: Sequence[str]) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "experiments.json").write_text(json.dumps(list(results), indent=1, default=_jsonable))
    text = ["# Experiments", "", "Produced by:", "", "```", *commands, "```", "", markdown_table(results), ""]
    for r in results:
        text.append(f"{r['dataset']}: operating points tuned on scenes {r['tune_scenes']}, scored on "
                    f"{r['test_scenes']}.")
        for tag, ch in r["chosen"].items():
            text.append(f"- {tag}: " + "; ".join(f"{k}-oriented tau_t {v['tau_t']:.2e}, tau_r {v['tau_r']:.2e}"
                                                  for k, v in ch.items()))
        text.append("")
    path = out_dir / "experiments.md"
    path.write_text("\n".join(text))
    return path


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    raise TypeError(type(x))


ABLATION = {
    "paper model (decoupled, n_px-dependent, C')": {},
    "isotropic translation": {"translation": "isotropic"},
    "constant sigmas (no n_px dependence)": {"pixel_dependent": False},
    "camera frame instead of C'": {"frame": "camera"},
}


def run_ablation(setup: ExperimentSetup, preset: str, out_dir: Path, workers: int = 2,
                 log: Callable[[str], None] = print, paper_run: Path | None = None) -> dict:
    """The covariance-model ablation: each variant tuned (recall-oriented rule) on the tuning scenes and scored
    on the others, with the motion model of ``preset``. ``paper_run``: the HDF5 of an existing run of ``preset``
    itself (the unchanged paper model), reused instead of tracking again."""
    tune, test, radius, _, pf_tune = _protocol(setup, workers)
    base = load_preset(preset)
    rows, chosen = [], {}
    for i, (label, change) in enumerate(ABLATION.items()):
        if not change and paper_run is not None:
            h5 = Path(paper_run)
        else:
            cfg = dataclasses.replace(base, covariance=dataclasses.replace(base.covariance, **change))
            h5 = _run_tracker(setup, cfg, out_dir / "runs", f"ablation{i}", log)
        outputs = TrackOutputs.from_h5(h5)
        points = sweep(setup.dataset, outputs, radius, tune, workers)
        for kind, op in choose(points, pf_tune).items():
            chosen[f"{label} ({kind})"] = dataclasses.asdict(op)
            rows.append((f"{label} ({kind})", outputs.estimates(op.tau_t, op.tau_r, radius)))
    scores = _score(setup.dataset, rows, test, workers)
    return {"dataset": setup.name, "preset": preset, "tune_scenes": tune, "test_scenes": test, "chosen": chosen,
            "table": {name: {"recall": r, "precision": p} for name, (r, p) in scores.items()}}


def write_presets(result: dict, tag: str, presets: dict[str, str]) -> list[Path]:
    """Write the chosen operating points of run ``tag`` into the shipped presets ``{kind: preset name}``, but
    only points that are at least as good as the per-frame estimates in both recall and precision on the tuning
    scenes (a degenerate choice, e.g. recall 0.01 at the required precision, leaves the preset unchanged)."""
    from tracker.config import PRESETS_DIR

    written = []
    pf = result["per_frame_tune"]
    for kind, name in presets.items():
        op = result["chosen"][tag][kind]
        if op["recall"] < pf["recall"] or op["precision"] < pf["precision"]:
            continue
        path = PRESETS_DIR / f"{name}.yaml"
        lines = path.read_text().splitlines()
        out = [ln for ln in lines if not ln.startswith("output:") and not ln.startswith("# tuned:")]
        out.append(f"# tuned: {kind}-oriented rule on {result['dataset']} scenes {result['tune_scenes']} "
                   "(tracker experiments)")
        out.append(f"output: {{tau_t: {op['tau_t']:.3e}, tau_r: {op['tau_r']:.3e}}}")
        path.write_text("\n".join(out) + "\n")
        written.append(path)
    return written


def figures(result: dict, per_frame: tuple[float, float] | None, out: Path) -> Path:
    """PR figure of one dataset: the Pareto front of each run's sweep and the chosen operating points."""
    from tracker.viz import plot_pr_curves

    curves, points = {}, {}
    for tag, pts in result["sweeps"].items():
        front = pareto_front([OperatingPoint(**p) for p in pts])
        curves[tag] = ([p.recall for p in front], [p.precision for p in front])
    for tag, ch in result["chosen"].items():
        for kind, p in ch.items():
            if tag != "short-horizon" or kind == "recall":
                points[f"{tag} ({kind})"] = (p["recall"], p["precision"])
    if per_frame is not None:
        points["per-frame"] = per_frame
    return plot_pr_curves(curves, out, points, title=f"{result['dataset']}: tuning scenes {result['tune_scenes']}")


def pictures(setup: ExperimentSetup, result: dict, tag: str, figures_dir: Path, video_dir: Path,
             every: int = 70) -> list[Path]:
    """Overlays (every ``every``-th frame) and a video of the first scored scene (per-frame red, tracker
    recall-oriented green), and the figure-1 plot for the scene's first GT instance."""
    from bop.layout import DatasetLayout
    from tracker.viz import angle_series, plot_angle_series, write_scene_overlays

    layout = DatasetLayout(setup.dataset)
    infos = read_models_info(layout.models_dir / "models_info.json")
    radius = {i: m.bounding_sphere_radius for i, m in infos.items()}
    sid = result["test_scenes"][0]
    op = result["chosen"][tag]["recall"]
    tracked = TrackOutputs.from_h5(Path(result["runs"][tag]), [sid]).estimates(op["tau_t"], op["tau_r"], radius)
    per_frame = [e for e in read_results(setup.detections, strict=False)[0] if e.scene_id == sid]
    files = write_scene_overlays(setup.dataset, sid, per_frame, tracked, video_dir, every=every)
    figures_dir.mkdir(parents=True, exist_ok=True)
    kept = []
    for f in files:
        if f.suffix == ".png":
            target = figures_dir / f"{setup.name}_overlay_{f.name}"
            f.replace(target)
            kept.append(target)
    label = f"{tag.rsplit('-', 1)[0]} (recall)"
    series = [angle_series(setup.dataset, sid, 0, per_frame, "per-frame estimates"),
              angle_series(setup.dataset, sid, 0, tracked, label)]
    kept.append(plot_angle_series(series, figures_dir / f"{setup.name}_figure1.png",
                                  title=f"{setup.name} scene {sid}, GT instance 0: angle to its first-frame pose"))
    return kept + [f for f in files if f.suffix == ".mp4"]


def _inputs_key(setup: ExperimentSetup) -> dict:
    """What a cached result depends on: the inputs' paths, sizes and times, the presets and the split."""
    files = [setup.detections, *sorted(Path(setup.dataset).glob("test/*/scene_gt.json"))]
    return {"files": [[str(f), f.stat().st_size, f.stat().st_mtime_ns] for f in files],
            "presets": [load_preset(p).to_dict() for p in setup.motion_presets],
            "short_horizon": setup.short_horizon.to_dict(), "n_tune": setup.n_tune,
            "grid": [TAU_T_GRID, TAU_R_GRID]}


def _cached(path: Path, key: dict, compute: Callable[[], dict], log: Callable[[str], None]) -> dict:
    """Reuse a stored result when its inputs are unchanged (a rerun after an interruption or a plot fix)."""
    key = json.loads(json.dumps(key, default=_jsonable))
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored.get("key") == key:
            log(f"{path}: inputs unchanged, reusing the stored result")
            return stored["result"]
    result = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"key": key, "result": result}, default=_jsonable))
    tmp.replace(path)
    return result


def run_experiments(static: tuple[Path, Path] | None, dynamic: tuple[Path, Path] | None, out_dir: Path,
                    workers: int = 2, n_tune: int = 3, ablation: bool = True, update_presets: bool = False,
                    video_dir: Path | None = None, commands: Sequence[str] = (),
                    log: Callable[[str], None] = print) -> Path:
    """Everything of the paper's evaluation for the given ``(dataset, detections)`` pairs; writes
    ``out_dir/experiments.md`` and ``.json`` and ``out_dir/figures/``."""
    out_dir = Path(out_dir)
    work = (video_dir or out_dir / "work")
    results, ablations = [], []
    short = load_preset("short-horizon")
    short_cv = dataclasses.replace(load_preset("const-velocity-recall"), name="short-horizon", graph=short.graph,
                                   tracks=short.tracks)
    setups = []
    if static is not None:
        setups.append((ExperimentSetup(Path(static[0]).name, Path(static[0]), Path(static[1]),
                                       ("const-pose-recall", "const-velocity-recall"), short,
                                       n_tune), "const-pose-recall"))
    if dynamic is not None:
        setups.append((ExperimentSetup(Path(dynamic[0]).name, Path(dynamic[0]), Path(dynamic[1]),
                                       ("const-velocity-recall",), short_cv, n_tune), "const-velocity-recall"))
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    for setup, main_tag in setups:
        res = _cached(work / setup.name / "result.json", _inputs_key(setup),
                      lambda setup=setup: run_dataset_experiments(setup, work / setup.name, workers, log), log)
        results.append(res)
        pf = res["per_frame_tune"]
        figures(res, (pf["recall"], pf["precision"]), figs / f"{setup.name}_pr.png")
        pictures(setup, res, main_tag, figs, work / setup.name / "video")
        if update_presets:
            name = main_tag.rsplit("-", 1)[0]
            write_presets(res, main_tag, {"recall": f"{name}-recall", "precision": f"{name}-precision"})
        if ablation:
            paper_run = res["runs"].get(main_tag)
            ablations.append(_cached(
                work / setup.name / "ablation.json", _inputs_key(setup),
                lambda setup=setup, tag=main_tag, run=paper_run: run_ablation(setup, tag, work / setup.name, workers,
                                                                             log, run), log))
    path = write_results(results, out_dir, commands)
    if ablations:
        lines = ["", "## Covariance-model ablation", ""]
        for ab in ablations:
            lines.append(f"{ab['dataset']} ({ab['preset']} motion model; tuned on scenes {ab['tune_scenes']}, "
                         f"scored on {ab['test_scenes']}):")
            lines.append("")
            lines.append(markdown_table([ab]))
            lines.append("")
        with open(path, "a") as fh:
            fh.write("\n".join(lines))
        (out_dir / "ablation.json").write_text(json.dumps(ablations, indent=1, default=_jsonable))
    return path
