"""The paper's experiments on generated data: the main table, precision-recall sweeps with operating points
chosen on held-out scenes, the covariance-model ablation, and the pictures.

Protocol (the paper's, made explicit):
- each motion model is run once per dataset and motion-model variant (its noise levels and association gates:
  the paper chose "the prediction thresholds and the variances of the motion models" on the same sweep); the
  stored per-frame track covariances are re-thresholded for every operating point (validity and duplicate
  suppression re-applied, no re-optimisation); optionally (``fit_covariance``, ``--fit-covariance``) a second
  round tries the chosen variants with the measurement covariance sigma(n_px) fitted to the estimator on the
  tuning scenes. Off by default: the shipped presets keep the paper's HOPE-Video fit, which is meant for real
  CosyPose estimates, rather than a fit to the simulator (whose sigmas are that fit x 0.7 by construction);
- operating points (variant and thresholds) are chosen on the first ``n_tune`` scenes by the paper's rule:
  recall-oriented = the highest recall with precision at least the per-frame estimates' precision;
  precision-oriented = the highest precision with recall at least the per-frame recall; the chosen variants are
  then run on every scene and the rows scored on the remaining scenes; the short-horizon baseline and the
  covariance ablation use the recall-oriented variant of the dataset's main motion model;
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
from tracker.config import TrackerConfig, load_preset, merge
from tracker.covariance import ellipsoid_volumes
from tracker.output import suppress

# Covariance-volume thresholds swept (sqrt(det) of the 3x3 blocks): a static object tracked for 1 s reaches
# ~1e-10 m^3 and ~1e-7 rad^3, a fresh track ~1e-6 m^3 and ~1e-3 rad^3.
TAU_T_GRID = tuple(float(x) for x in np.logspace(-10.5, -3.5, 9))  # m^3
TAU_R_GRID = tuple(float(x) for x in np.logspace(-8.0, -1.0, 9))  # rad^3

# Motion-model variants tried on the tuning scenes, as changes ({section: {key: value}}) to the untuned
# configuration (``base_config``: the authors' values); the first is that configuration itself. Constant
# velocity: white-noise-on-acceleration PSDs around the
# authors' 0.1 m^2/s^3 / 1 rad^2/s^3 and around what SynthHOPEDynamic's DMP motion has (velocity increments of
# the ground truth give ~2 m^2/s^3 and ~5 rad^2/s^3), each with the paper's 10 deg rotation gate and a 30 deg
# one (10 deg is below twice the simulated rotation noise of small objects: see results/dynamic_analysis.md).
VELOCITY_VARIANTS: tuple[dict, ...] = (
    {},
    {"association": {"gate_r_deg": 30.0}},
    {"motion": {"accel_noise_t": 1.0, "accel_noise_r": 2.0}},
    {"motion": {"accel_noise_t": 1.0, "accel_noise_r": 2.0}, "association": {"gate_r_deg": 30.0}},
    {"motion": {"accel_noise_t": 2.0, "accel_noise_r": 5.0}},
    {"motion": {"accel_noise_t": 2.0, "accel_noise_r": 5.0}, "association": {"gate_r_deg": 30.0}},
    {"motion": {"accel_noise_t": 5.0, "accel_noise_r": 20.0}, "association": {"gate_r_deg": 30.0}},
)
# Constant velocity on static objects: the authors' noise and 100x less (the objects do not move), each with the
# 10 deg gate and the 20 deg one.
STATIC_VELOCITY_VARIANTS: tuple[dict, ...] = (
    {},
    {"association": {"gate_r_deg": 20.0}},
    {"motion": {"accel_noise_t": 1.0e-3, "accel_noise_r": 1.0e-2}},
    {"motion": {"accel_noise_t": 1.0e-3, "accel_noise_r": 1.0e-2}, "association": {"gate_r_deg": 20.0}},
)
POSE_VARIANTS: tuple[dict, ...] = (
    {},
    {"association": {"gate_r_deg": 20.0}},
    {"motion": {"pose_noise_t": 1.0e-6, "pose_noise_r": 1.0e-5}},
)


# Where the tuning starts: the authors' parameter sets (design notes, SI units), not the shipped presets, which
# `--update-presets` rewrites (tuning from them would make every run start where the last one ended).
AUTHORS: dict[str, dict] = {
    "const-pose-recall": {"motion": {"model": "constant_pose", "pose_noise_t": 1.0e-8, "pose_noise_r": 1.0e-7},
                          "association": {"gate_t": 0.1, "gate_r_deg": 10.0},
                          "graph": {"horizon": 30, "marginalize": True},
                          "output": {"tau_t": 2.5e-5, "tau_r": 1.2e-4}},
    "const-velocity-recall": {"motion": {"model": "constant_velocity", "accel_noise_t": 0.1, "accel_noise_r": 1.0},
                              "association": {"gate_t": 0.1, "gate_r_deg": 10.0},
                              "graph": {"horizon": 30, "marginalize": True},
                              "output": {"tau_t": 5.0e-6, "tau_r": 1.87e-3}},
}


def base_config(preset: str) -> TrackerConfig:
    """The untuned configuration of a motion preset: the authors' values where known, else the preset."""
    if preset in AUTHORS:
        return merge(TrackerConfig(name=preset), AUTHORS[preset], f"tracker.experiments.AUTHORS[{preset!r}]")
    return load_preset(preset)


def apply_changes(cfg: TrackerConfig, change: dict) -> TrackerConfig:
    """``cfg`` with ``{section: {key: value}}`` replaced (a motion-model variant)."""
    for section, values in change.items():
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **values)})
    return cfg


def variant_label(change: dict) -> str:
    """Short text for a variant: ``preset`` for no change, else its keys and values."""
    parts = [f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for sec, d in change.items()
             if sec != "covariance" for k, v in d.items()]
    if "covariance" in change:
        parts.append("fitted covariance")
    return ", ".join(parts) or "preset"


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
    variants: dict[str, tuple[dict, ...]] = field(default_factory=dict)  # preset -> variants (default: ({},))
    main: str = ""  # motion preset whose recall-oriented variant the short horizon and the ablation use
    fit_covariance: bool = False  # also try the chosen variants with the covariance fitted on the tuning scenes

    def variants_of(self, preset: str) -> tuple[dict, ...]:
        return self.variants.get(preset) or ({},)

    @property
    def main_preset(self) -> str:
        return self.main or self.motion_presets[0]


def input_seeds(setup: ExperimentSetup) -> dict:
    """The seeds the inputs were made with, where they say: the dataset's (``dataset_config.yaml``) and the
    simulated estimates' (``sim.seed`` of the sidecar); ``None`` where unknown (e.g. a real estimator)."""
    import yaml

    out: dict = {"dataset": None, "measurements": None}
    cfg = Path(setup.dataset) / "dataset_config.yaml"
    if cfg.is_file():
        out["dataset"] = (yaml.safe_load(cfg.read_text()) or {}).get("seed")
    side = Path(setup.detections).with_suffix(".sidecar.json")
    if side.is_file():
        out["measurements"] = (json.loads(side.read_text()).get("sim") or {}).get("seed")
    return out


def fitted_covariance(setup: ExperimentSetup, scene_ids: Sequence[int]) -> dict:
    """The paper's sigma(n_px) = a exp(-b n_px) fitted to this estimator's errors on ``scene_ids`` (as the paper
    fitted it on HOPE-Video; ``tracker fit-covariance``), as a ``covariance`` section."""
    from tracker.fit_covariance import fit_errors, matched_errors

    fit = fit_errors(matched_errors(setup.dataset, setup.detections, scene_ids=list(scene_ids)))
    c = fit.config()
    return {k: float(f"{getattr(c, k):.4g}") for k in ("xy_a", "xy_b", "z_a", "z_b", "rot_a", "rot_b")}


def _run_tracker(setup: ExperimentSetup, cfg: TrackerConfig, out_dir: Path, tag: str, log: Callable,
                 scene_ids: Sequence[int] | None = None) -> Path:
    from tracker.offline import run_dataset

    out_dir.mkdir(parents=True, exist_ok=True)
    csv = out_dir / f"{tag}_{setup.name}-test.csv"
    t0 = time.perf_counter()
    summary = run_dataset(setup.dataset, setup.detections, cfg, csv,
                          scene_ids=list(scene_ids) if scene_ids is not None else None)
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


def _choose_pooled(pooled: Sequence[tuple[int, OperatingPoint]], per_frame: tuple[float, float]
                   ) -> tuple[dict[str, OperatingPoint], dict[str, int]]:
    """The paper's rule over the pooled sweeps of all variants: the chosen points and their variants' indices."""
    chosen = choose([p for _, p in pooled], per_frame)
    return chosen, {kind: next(vi for vi, p in pooled if p is op) for kind, op in chosen.items()}


def run_dataset_experiments(setup: ExperimentSetup, out_dir: Path, workers: int = 2,
                            log: Callable[[str], None] = print) -> dict:
    """Tune on the first ``n_tune`` scenes, score the rest: per-frame, short-horizon and each motion model at
    its recall- and precision-oriented operating points; the full sweeps are kept for the PR figure."""
    tune, test, radius, per_frame, pf_tune = _protocol(setup, workers)
    log(f"{setup.name}: tuning on scenes {tune}, scoring on {test}")
    log(f"  per-frame on the tuning scenes: recall {pf_tune[0]:.3f} precision {pf_tune[1]:.3f}")
    rows: list[tuple[str, list[Estimate]]] = [("per-frame", per_frame)]
    fitted: dict | None = None
    result: dict = {"dataset": setup.name, "tune_scenes": tune, "test_scenes": test, "sweeps": {}, "chosen": {},
                    "per_frame_tune": {"recall": pf_tune[0], "precision": pf_tune[1]}, "runs": {},
                    "variants": {}, "chosen_variant": {}}
    for tag in setup.motion_presets:
        base = base_config(tag)
        variants = list(setup.variants_of(tag))
        # every variant on the tuning scenes (all scenes at once when there is only one), sweeps pooled
        pooled: list[tuple[int, OperatingPoint]] = []
        full: dict[int, Path] = {}
        result["variants"][tag] = []

        def try_variant(vi: int, change: dict, only_one: bool, tag=tag, base=base, full=full, pooled=pooled):
            h5 = _run_tracker(setup, apply_changes(base, change), out_dir / "runs", f"{tag}_v{vi}", log,
                              None if only_one else tune)
            if only_one:
                full[vi] = h5
            points = sweep(setup.dataset, TrackOutputs.from_h5(h5), radius, tune, workers)
            pooled.extend((vi, p) for p in points)
            result["variants"][tag].append({"change": change, "label": variant_label(change),
                                            "front": [dataclasses.asdict(p) for p in pareto_front(points)],
                                            "chosen": {k: dataclasses.asdict(v)
                                                       for k, v in choose(points, pf_tune).items()}})

        for vi, change in enumerate(variants):
            try_variant(vi, change, len(variants) == 1 and not setup.fit_covariance)
        chosen, which = _choose_pooled(pooled, pf_tune)
        if setup.fit_covariance:
            # second round: the chosen variants with the measurement covariance fitted to this estimator
            if fitted is None:
                fitted = fitted_covariance(setup, tune)
                result["fitted_covariance"] = fitted
                log(f"  measurement covariance fitted on the tuning scenes: {fitted}")
            for vi in sorted(set(which.values())):
                variants.append({**variants[vi], "covariance": fitted})
                try_variant(len(variants) - 1, variants[-1], False)
            chosen, which = _choose_pooled(pooled, pf_tune)
        result["sweeps"][tag] = [dataclasses.asdict(p) for _, p in pooled]
        result["chosen"][tag] = {k: dataclasses.asdict(v) for k, v in chosen.items()}
        result["chosen_variant"][tag] = {k: {"index": vi, "change": variants[vi], "label": variant_label(variants[vi])}
                                         for k, vi in which.items()}
        for kind in ("recall", "precision"):
            op, vi = chosen[kind], which[kind]
            if vi not in full:  # the chosen variant on every scene
                full[vi] = _run_tracker(setup, apply_changes(base, variants[vi]), out_dir / "runs", f"{tag}_v{vi}",
                                        log)
            if kind == "recall":
                result["runs"][tag] = str(full[vi])
            log(f"  {tag} {kind}-oriented: {variant_label(variants[vi])}, tau_t {op.tau_t:.2e} tau_r "
                f"{op.tau_r:.2e} (tuning: recall {op.recall:.3f} precision {op.precision:.3f})")
            rows.append((f"{tag.rsplit('-', 1)[0]} ({kind})",
                         TrackOutputs.from_h5(full[vi]).estimates(op.tau_t, op.tau_r, radius)))
    # the short-horizon baseline: the main model's recall-oriented variant on the last few frames
    main_change = result["chosen_variant"].get(setup.main_preset, {}).get("recall", {}).get("change", {})
    short_cfg = apply_changes(setup.short_horizon, {k: v for k, v in main_change.items() if k != "graph"})
    h5 = _run_tracker(setup, short_cfg, out_dir / "runs", "short-horizon", log)
    result["runs"]["short-horizon"] = str(h5)
    outputs = TrackOutputs.from_h5(h5)
    points = sweep(setup.dataset, outputs, radius, tune, workers)
    op = choose(points, pf_tune)["recall"]
    result["sweeps"]["short-horizon"] = [dataclasses.asdict(p) for p in points]
    result["chosen"]["short-horizon"] = {"recall": dataclasses.asdict(op)}
    log(f"  short-horizon recall-oriented: tau_t {op.tau_t:.2e} tau_r {op.tau_r:.2e} (tuning: recall "
        f"{op.recall:.3f} precision {op.precision:.3f})")
    rows.append(("short-horizon", outputs.estimates(op.tau_t, op.tau_r, radius)))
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
        seeds = r.get("seeds") or {}
        text.append(f"{r['dataset']} (dataset seed {seeds.get('dataset')}, measurement seed "
                    f"{seeds.get('measurements')}): operating points tuned on scenes {r['tune_scenes']}, scored on "
                    f"{r['test_scenes']}.")
        for tag, ch in r["chosen"].items():
            var = r.get("chosen_variant", {}).get(tag, {})
            text.append(f"- {tag}: " + "; ".join(
                f"{k}-oriented " + (f"[{var[k]['label']}] " if k in var else "")
                + f"tau_t {v['tau_t']:.2e}, tau_r {v['tau_r']:.2e}" for k, v in ch.items()))
        text.append("")
    text += ["Scores: BOP AR (mean recall over VSD, MSSD, MSPD and their thresholds) and precision (matched / "
             "submitted estimates, same errors and thresholds), every frame, GT instances with visib_fract >= 0.05. "
             "Variants in brackets are the motion-model changes the rule chose (`preset` = none: the "
             "authors' values). Figures in `figures/`: PR fronts of the sweeps on the tuning scenes with the chosen "
             "points (`*_pr.png`), overlays of the first scored scene (per-frame estimates red, tracker green), and "
             "the figure-1 plot (`*_figure1.png`). What limits the dynamic results: `dynamic_analysis.md`.", ""]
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
                 log: Callable[[str], None] = print, paper_run: Path | None = None,
                 change: dict | None = None) -> dict:
    """The covariance-model ablation: each variant tuned (recall-oriented rule) on the tuning scenes and scored
    on the others, with the motion model of ``preset`` (with ``change`` applied: the chosen motion variant).
    ``paper_run``: the HDF5 of an existing run of that configuration (the unchanged paper model), reused instead
    of tracking again."""
    tune, test, radius, _, pf_tune = _protocol(setup, workers)
    base = apply_changes(base_config(preset), change or {})
    rows, chosen = [], {}
    for i, (label, cov_change) in enumerate(ABLATION.items()):
        if not cov_change and paper_run is not None:
            h5 = Path(paper_run)
        else:
            cfg = dataclasses.replace(base, covariance=dataclasses.replace(base.covariance, **cov_change))
            h5 = _run_tracker(setup, cfg, out_dir / "runs", f"ablation{i}", log)
        outputs = TrackOutputs.from_h5(h5)
        points = sweep(setup.dataset, outputs, radius, tune, workers)
        for kind, op in choose(points, pf_tune).items():
            chosen[f"{label} ({kind})"] = dataclasses.asdict(op)
            rows.append((f"{label} ({kind})", outputs.estimates(op.tau_t, op.tau_r, radius)))
    scores = _score(setup.dataset, rows, test, workers)
    return {"dataset": setup.name, "preset": preset, "variant": variant_label(change or {}), "tune_scenes": tune,
            "test_scenes": test, "chosen": chosen,
            "table": {name: {"recall": r, "precision": p} for name, (r, p) in scores.items()}}


def _flow(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):  # YAML 1.1 floats need a dot in the mantissa ("1.0e-08", not "1e-08")
        if value == 0.0 or 1e-3 <= abs(value) < 1e4:
            text = f"{value:g}"
            return text if "." in text else text + ".0"
        return f"{value:.3e}"
    return str(value)


def write_presets(result: dict, tag: str, presets: dict[str, str], presets_dir: Path | None = None) -> list[Path]:
    """Write the chosen operating points of run ``tag`` (thresholds and motion variant) into the presets
    ``{kind: preset name}``, but only points that are at least as good as the per-frame estimates in both recall
    and precision on the tuning scenes (a degenerate choice, e.g. recall 0.01 at the required precision, leaves
    the preset unchanged). Leading comment lines are kept; sections are written as one-line YAML mappings."""
    import yaml

    from tracker.config import PRESETS_DIR

    written = []
    pf = result["per_frame_tune"]
    for kind, name in presets.items():
        op = result["chosen"][tag][kind]
        if op["recall"] < pf["recall"] or op["precision"] < pf["precision"]:
            continue
        path = Path(presets_dir or PRESETS_DIR) / f"{name}.yaml"
        text = path.read_text()
        data = yaml.safe_load(text) or {}
        change = result.get("chosen_variant", {}).get(tag, {}).get(kind, {}).get("change", {})
        base = AUTHORS.get(tag, {})
        for section in ("motion", "association", "covariance"):  # whole sections: nothing left from a last tuning
            if section in base or section in change:
                data[section] = {**(data.get(section) or {}), **base.get(section, {}), **change.get(section, {})}
        data["output"] = {**(data.get("output") or {}), "tau_t": float(f"{op['tau_t']:.3e}"),
                          "tau_r": float(f"{op['tau_r']:.3e}")}
        comments = []
        for ln in text.splitlines():
            if not ln.startswith("#"):
                break
            comments.append(ln)
        out = comments + [f"{k}: {_flow(v)}" for k, v in data.items()]
        out.append(f"# tuned: {kind}-oriented rule on {result['dataset']} scenes {result['tune_scenes']} "
                   f"(tracker experiments): {variant_label(change)}")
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
    """What a cached result depends on: the inputs' contents (detections and ground truth, so that re-measuring
    with the same seed, as ``make experiments`` does, keeps the cache), the presets, variants and the split."""
    import hashlib

    files = [setup.detections, *sorted(Path(setup.dataset).glob("test/*/scene_gt.json"))]
    return {"files": [[str(f), hashlib.sha256(f.read_bytes()).hexdigest()] for f in files],
            "presets": [base_config(p).to_dict() for p in setup.motion_presets],
            "short_horizon": setup.short_horizon.to_dict(), "n_tune": setup.n_tune, "variants": setup.variants,
            "fit_covariance": setup.fit_covariance,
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
                    log: Callable[[str], None] = print, fit_covariance: bool = False) -> Path:
    """Everything of the paper's evaluation for the given ``(dataset, detections)`` pairs; writes
    ``out_dir/experiments.md`` and ``.json`` and ``out_dir/figures/``."""
    out_dir = Path(out_dir)
    work = (video_dir or out_dir / "work")
    results, ablations = [], []
    short = load_preset("short-horizon")
    short_cv = dataclasses.replace(base_config("const-velocity-recall"), name="short-horizon", graph=short.graph,
                                   tracks=short.tracks)
    setups = []
    if static is not None:
        setups.append((ExperimentSetup(Path(static[0]).name, Path(static[0]), Path(static[1]),
                                       ("const-pose-recall", "const-velocity-recall"), short, n_tune,
                                       {"const-pose-recall": POSE_VARIANTS,
                                        "const-velocity-recall": STATIC_VELOCITY_VARIANTS},
                                       "const-pose-recall", fit_covariance), "const-pose-recall"))
    if dynamic is not None:
        setups.append((ExperimentSetup(Path(dynamic[0]).name, Path(dynamic[0]), Path(dynamic[1]),
                                       ("const-velocity-recall",), short_cv, n_tune,
                                       {"const-velocity-recall": VELOCITY_VARIANTS}, "const-velocity-recall",
                                       fit_covariance),
                       "const-velocity-recall"))
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    for setup, main_tag in setups:
        res = _cached(work / setup.name / "result.json", _inputs_key(setup),
                      lambda setup=setup: run_dataset_experiments(setup, work / setup.name, workers, log), log)
        res = {**res, "seeds": input_seeds(setup)}
        results.append(res)
        pf = res["per_frame_tune"]
        figures(res, (pf["recall"], pf["precision"]), figs / f"{setup.name}_pr.png")
        pictures(setup, res, main_tag, figs, work / setup.name / "video")
        if update_presets:
            name = main_tag.rsplit("-", 1)[0]
            write_presets(res, main_tag, {"recall": f"{name}-recall", "precision": f"{name}-precision"})
        if ablation:
            paper_run = res["runs"].get(main_tag)
            change = res.get("chosen_variant", {}).get(main_tag, {}).get("recall", {}).get("change", {})
            ablations.append(_cached(
                work / setup.name / "ablation.json", _inputs_key(setup),
                lambda setup=setup, tag=main_tag, run=paper_run, ch=change: run_ablation(
                    setup, tag, work / setup.name, workers, log, run, ch), log))
    path = write_results(results, out_dir, commands)
    if ablations:
        lines = ["", "## Covariance-model ablation", ""]
        for ab in ablations:
            lines.append(f"{ab['dataset']} ({ab['preset']} motion model [{ab.get('variant', 'preset')}]; tuned on "
                         f"scenes {ab['tune_scenes']}, "
                         f"scored on {ab['test_scenes']}):")
            lines.append("")
            lines.append(markdown_table([ab]))
            lines.append("")
        with open(path, "a") as fh:
            fh.write("\n".join(lines))
        (out_dir / "ablation.json").write_text(json.dumps(ablations, indent=1, default=_jsonable))
    return path
