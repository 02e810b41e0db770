"""The paper's experiments on generated data: the main table with its uncertainty over measurement seeds,
precision-recall sweeps with operating points chosen on held-out scenes, the covariance-model ablation, the
pictures, and for every row of the table the tuned configuration and the command that reproduces it.

Protocol (the paper's, made explicit):
- per estimator (a ``synth measure`` profile, or given per-frame CSVs) and dataset, the motion models start from
  the authors' parameters (the shipped ``authors-*`` presets) and each is tried with a few motion-model variants
  (noise levels and association gates: the paper chose "the prediction thresholds and the variances of the
  motion models" on the same sweep). Every variant is tracked once on the tuning scenes and its stored per-frame
  track covariances are re-thresholded for every (tau_t, tau_r, min_meas) of the grid (validity, the
  confirmation count and duplicate suppression re-applied exactly as the tracker applies them, no
  re-optimisation). Optionally (``fit_covariance``) a second
  round tries the chosen variants with sigma(n_px) fitted to the estimator on the tuning scenes;
- operating points (variant and thresholds) are chosen on the tuning scenes of the first measurement seed by the
  paper's rule: recall-oriented = the highest recall with precision at least the per-frame estimates'
  precision; precision-oriented = the highest precision with recall at least the per-frame recall. Where no
  point meets the rule the closest one is taken and the row is marked (``met: false``). The short-horizon
  baseline (the same method on the last 3 frames, older information forgotten) gets thresholds of its own: the
  main motion model's recall-oriented variant on the short horizon, its own sweep, the recall-oriented rule.
  Estimators after the first try only the variants the first one's rule chose (their thresholds are swept
  anew): the variant search is the expensive part and the misspecified profile is about the same errors;
- the chosen configurations (``results/tuned/*.yaml``: full configs for ``tracker run --config``) are run on the
  scoring scenes, which must not overlap the tuning scenes, for every measurement seed (the other seeds re-run
  the chosen configurations only, no tuning); each row is written as the BOP results CSV ``tracker run`` would
  write and scored from that file, so ``tracker run --config`` + ``tracker eval`` give the stored number;
- scores: BOP AR (mean of VSD, MSSD, MSPD recalls) and precision with the same errors and thresholds,
  visib_fract >= 0.05, every frame; the table gives mean +- sample standard deviation over the seeds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.formats.sidecar import read_sidecar, sidecar_path
from posebop.formats.tracks import iter_scenes
from posebop.models import read_models_info
from posebop.results import Estimate, read_results, write_results
from posecore.cli import Progress
from posecore.engine import Engine, as_engine, thread_env
from posecore.errors import UserError
from posecore.geometry import invert
from tracker.config import OutputConfig, TrackerConfig, config_yaml, load_preset, preset_names
from tracker.output import confidence_scores, ellipsoid_volumes, output_flags

# Covariance-volume thresholds swept (sqrt(det) of the 3x3 blocks): a static object tracked for 1 s reaches
# ~1e-10 m^3 and ~1e-7 rad^3, a fresh track ~1e-6 m^3 and ~1e-3 rad^3. Rounded to 3 significant digits so that a
# threshold written into a tuned config reads back as the very float the row was scored with.
TAU_T_GRID = tuple(float(f"{x:.3g}") for x in np.logspace(-10.5, -3.5, 9))  # m^3
TAU_R_GRID = tuple(float(f"{x:.3g}") for x in np.logspace(-8.0, -1.0, 9))  # rad^3
# Confirmation counts (``output.min_meas``) swept with the thresholds: a track outputs only from that many
# measurements on. Most tracks started by a gross error end within a few frames while their first states can
# already be under the thresholds; the count is the largest lever on precision the authors-oracle ablation found.
MIN_MEAS_GRID = (0, 5, 10)

# Motion-model variants tried on the tuning scenes, as changes ({section: {key: value}}) to the authors'
# configuration of the model (``base_config``); the first is that configuration itself. Constant velocity:
# white-noise-on-acceleration PSDs around the authors' 0.1 m^2/s^3 / 1 rad^2/s^3 and around what
# SynthHOPEDynamic's DMP motion has (velocity increments of the ground truth give ~2 m^2/s^3 and ~5 rad^2/s^3),
# each with the paper's 10 deg rotation gate and a 30 deg one (10 deg is below twice the simulated rotation noise
# of small objects: see results/dynamic_analysis.md).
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

# The paper's short-horizon baseline: the same method on the last 3 frames (0.1 s at 30 fps). Older information
# is forgotten rather than marginalised, and so is a track unseen for 3 frames.
SHORT_HORIZON: dict = {"graph": {"horizon": 3, "marginalize": False}, "tracks": {"max_unseen_s": 0.1}}
SHORT = "short-horizon"
# The shipped presets that are copies of tuned rows (``results/tuned/{file}.yaml``), copied by hand after a run:
# results never feed back into the package by themselves.
SHIPPED_TUNED = {
    "const-pose-recall": "cosypose_SynthHOPEStatic_const-pose-recall",
    "const-pose-precision": "cosypose_SynthHOPEStatic_const-pose-precision",
    "const-velocity-recall": "cosypose_SynthHOPEDynamic_const-velocity-recall",
    "const-velocity-precision": "cosypose_SynthHOPEDynamic_const-velocity-precision",
    "short-horizon": "cosypose_SynthHOPEStatic_short-horizon",
}
KINDS = ("recall", "precision")
MARK = "\u2020"  # dagger: the operating-point rule could not be met on the tuning scenes


def base_config(model: str) -> TrackerConfig:
    """Where the tuning of ``model`` (``const-pose`` / ``const-velocity``) starts: the authors' recall-oriented
    parameters, the shipped preset ``authors-{model}-recall`` (never the tuned presets, which are copies of what
    this harness wrote: tuning from them would make every run start where the last one ended)."""
    return dataclasses.replace(load_preset(f"authors-{model}-recall"), name=model)


def short_horizon_config(cfg: TrackerConfig) -> TrackerConfig:
    """``cfg`` on the short horizon (``SHORT_HORIZON``)."""
    return dataclasses.replace(apply_changes(cfg, SHORT_HORIZON), name=SHORT)


def apply_changes(cfg: TrackerConfig, change: dict) -> TrackerConfig:
    """``cfg`` with ``{section: {key: value}}`` replaced (a motion-model variant)."""
    for section, values in change.items():
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **values)})
    return cfg


def with_output(cfg: TrackerConfig, tau_t: float, tau_r: float, min_meas: int | None = None) -> TrackerConfig:
    """``cfg`` with the output thresholds (and the confirmation count, when given)."""
    values = {"tau_t": tau_t, "tau_r": tau_r} if min_meas is None else {"tau_t": tau_t, "tau_r": tau_r,
                                                                         "min_meas": int(min_meas)}
    return dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, **values))


def variant_label(change: dict) -> str:
    """Short text for a variant: ``authors`` for no change, else its keys and values."""
    parts = [f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for sec, d in change.items()
             if sec != "covariance" for k, v in d.items()]
    if "covariance" in change:
        parts.append("fitted covariance")
    return ", ".join(parts) or "authors"


# ------------------------------------------------------------------------------------------------ the rule
@dataclass(frozen=True)
class OperatingPoint:
    tau_t: float
    tau_r: float
    recall: float
    precision: float
    min_meas: int = 0  # the confirmation count (output.min_meas) of the point


def pareto_front(points: Sequence[OperatingPoint]) -> list[OperatingPoint]:
    """Points not dominated in (recall, precision), sorted by recall."""
    front = [p for p in points if not any((q.recall >= p.recall and q.precision > p.precision)
                                          or (q.recall > p.recall and q.precision >= p.precision) for q in points)]
    return sorted(front, key=lambda p: p.recall)


def meets_rule(kind: str, point: OperatingPoint, per_frame: tuple[float, float]) -> bool:
    """Whether ``point`` satisfies the paper's constraint for ``kind``: recall-oriented needs precision >= the
    per-frame precision, precision-oriented needs recall >= the per-frame recall."""
    r0, p0 = per_frame
    return point.precision >= p0 if kind == "recall" else point.recall >= r0


def choose(points: Sequence[OperatingPoint], per_frame: tuple[float, float]) -> dict[str, OperatingPoint]:
    """The paper's rule: recall-oriented = max recall with precision >= per-frame precision; precision-oriented
    = max precision with recall >= per-frame recall. Where no point qualifies, the closest one: the highest
    precision (recall-oriented) or the highest recall (precision-oriented); :func:`meets_rule` tells which."""
    rec = [p for p in points if meets_rule("recall", p, per_frame)]
    pre = [p for p in points if meets_rule("precision", p, per_frame)]
    return {
        "recall": max(rec, key=lambda p: (p.recall, p.precision)) if rec else max(points, key=lambda p: p.precision),
        "precision": max(pre, key=lambda p: (p.precision, p.recall)) if pre else max(points, key=lambda p: p.recall),
    }


def fallback_text(kind: str, per_frame: tuple[float, float]) -> str:
    """What the rule fell back to when it could not be met."""
    r0, p0 = per_frame
    if kind == "recall":
        return (f"no operating point reached the per-frame precision {p0:.3f} on the tuning scenes; "
                "fell back to the point with the highest precision")
    return (f"no operating point reached the per-frame recall {r0:.3f} on the tuning scenes; "
            "fell back to the point with the highest recall")


# ------------------------------------------------------------------------------------ stored tracker runs
@dataclass
class TrackOutputs:
    """Every track state of one or more runs, per frame: enough to re-apply any output thresholds.

    ``frames[(scene_id, im_id)]`` = (T_co (n,4,4) in the frame's camera, obj_ids (n,), world positions (n,3),
    vol_t (n,), vol_r (n,), measurements of each track so far (n,)), tracks in id order, frames sorted.
    Computed with the same operations as the tracker's ``predict`` and ``run_dataset``, so that :meth:`estimates`
    gives the very floats ``tracker run`` writes at those thresholds.
    """

    frames: dict[tuple[int, int], tuple] = field(default_factory=dict)

    @classmethod
    def from_h5(cls, paths: Path | Sequence[Path], scene_ids: Sequence[int] | None = None) -> TrackOutputs:
        frames: dict[tuple[int, int], tuple] = {}
        for path in [paths] if isinstance(paths, (str, Path)) else paths:
            for scene in iter_scenes(path, scene_ids):
                sid = scene.scene_id
                T_cw = {int(i): invert(T) for i, T in zip(scene.camera_im_id, scene.camera_T_wc, strict=True)}
                per_im: dict[int, list] = {}
                for tr in scene.tracks.values():  # track-id order, as predict
                    n_meas = np.cumsum(np.asarray(tr.measured, dtype=np.int64))
                    for im, T, cov, n in zip(tr.im_id, tr.T_wo, tr.cov, n_meas, strict=True):
                        per_im.setdefault(int(im), []).append((tr.obj_id, T, cov, int(n)))
                for im, rows in per_im.items():
                    T_wo = np.stack([r[1] for r in rows])
                    cov = np.stack([r[2] for r in rows])
                    vt, vr = ellipsoid_volumes(cov)  # the tracker's own output volumes
                    T_co = np.stack([T_cw[im] @ T for T in T_wo])
                    frames[(sid, im)] = (T_co, np.array([r[0] for r in rows]), T_wo[:, :3, 3], vt, vr,
                                         np.array([r[3] for r in rows], dtype=np.int64))
        return cls(dict(sorted(frames.items())))

    def estimates(self, tau_t: float, tau_r: float, radius: dict[int, float], suppress_duplicates: bool = True,
                  suppress_scale: float = 1.0, min_meas: int = 0) -> list[Estimate]:
        """The tracker's output at thresholds (tau_t, tau_r) and confirmation count ``min_meas``: confident
        tracks, same-label duplicates suppressed, scored as the tracker scores them (``time`` -1)."""
        out = []
        rule = OutputConfig(tau_t=tau_t, tau_r=tau_r, suppress=suppress_duplicates,
                            suppress_radius_scale=suppress_scale, min_meas=min_meas)
        for (sid, im), (T_co, obj, pos, vt, vr, n) in self.frames.items():
            if not ((vt < tau_t) & (vr < tau_r) & (n >= min_meas)).any():
                continue
            scores = confidence_scores(vt, vr, tau_t, tau_r)
            _, keep = output_flags(obj, pos, vt, vr, scores, rule, radius, n_meas=n)  # the tracker's output rule
            for i in np.nonzero(keep)[0]:
                out.append(Estimate(sid, im, int(obj[i]), float(scores[i]), T_co[i], -1.0))
        return out

    def estimates_of(self, cfg: TrackerConfig, radius: dict[int, float]) -> list[Estimate]:
        """The output of ``cfg`` (its thresholds and suppression) from these states. The stored states hold no
        last-measured volumes, so the options that need them (``output.hold_s``, ``output.suppress_prefer``)
        are refused: run such a config with ``tracker run``."""
        o = cfg.output
        if o.hold_s > 0.0 or o.suppress_prefer != OutputConfig.suppress_prefer:
            raise UserError(f"{cfg.name}: re-thresholding stored runs applies the paper's output rule and the "
                            "confirmation count only (output.hold_s 0, output.suppress_prefer confidence); track "
                            "with this config instead")
        return self.estimates(o.tau_t, o.tau_r, radius, o.suppress, o.suppress_radius_scale, o.min_meas)


# ------------------------------------------------------------------------------------------- evaluation
def recall_precision(dataset: Path, items: Sequence[Path | tuple[str, Sequence[Estimate]]],
                     scene_ids: Sequence[int], workers: int | Engine) -> list[tuple[float, float]]:
    """(recall, precision) of each item (a results CSV or named estimates), in order, one evaluation pass
    (shared renders and error cache); ``workers``: local processes or an engine, one scene per task."""
    from poseeval.scoring import EvalSettings, evaluate

    if not items:
        return []
    engine = as_engine(workers)
    settings = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scene_ids), workers=engine.workers)
    return [(r.summary()["AR"], r.summary()["precision"])
            for r in evaluate(Path(dataset), list(items), settings, engine=engine)]


def output_grid() -> list[tuple[float, float, int]]:
    """The output rules swept: (tau_t, tau_r, min_meas)."""
    return [(tt, tr, n) for n in MIN_MEAS_GRID for tt in TAU_T_GRID for tr in TAU_R_GRID]


def _grid_estimates(outputs: TrackOutputs, radius: dict[int, float]) -> list[tuple[str, list[Estimate]]]:
    return [(f"t{tt:.3e}r{tr:.3e}n{n}", outputs.estimates(tt, tr, radius, min_meas=n)) for tt, tr, n in output_grid()]


def sweeps(dataset: Path, outputs: Sequence[TrackOutputs], radius: dict[int, float], scene_ids: Sequence[int],
           workers: int = 2, extra: Sequence[tuple[str, Sequence[Estimate]]] = (), batch: int = 4,
           ) -> tuple[list[list[OperatingPoint]], list[tuple[float, float]]]:
    """Recall and precision on ``scene_ids`` at every (tau_t, tau_r, min_meas) of the grid for each of
    ``outputs`` (evaluated ``batch`` runs per pass: fewer passes, bounded memory), and the scores of ``extra``."""
    grid = output_grid()
    points: list[list[OperatingPoint]] = []
    extra_scores: list[tuple[float, float]] = []
    subs = [TrackOutputs({k: v for k, v in o.frames.items() if k[0] in scene_ids}) for o in outputs]
    for start in range(0, max(len(subs), 1), batch):
        chunk = subs[start:start + batch]
        items: list = [] if start else list(extra)
        for o in chunk:
            items += _grid_estimates(o, radius)
        scores = recall_precision(dataset, items, scene_ids, workers)
        if not start:
            extra_scores, scores = scores[:len(extra)], scores[len(extra):]
        for k in range(len(chunk)):
            part = scores[k * len(grid):(k + 1) * len(grid)]
            points.append([OperatingPoint(tt, tr, r, p, n) for (tt, tr, n), (r, p) in zip(grid, part, strict=True)])
    return points, extra_scores


def sweep(dataset: Path, outputs: TrackOutputs, radius: dict[int, float], scene_ids: Sequence[int],
          workers: int = 2) -> list[OperatingPoint]:
    """Recall and precision on ``scene_ids`` at every (tau_t, tau_r) of the grid."""
    return sweeps(dataset, [outputs], radius, scene_ids, workers)[0][0]


# --------------------------------------------------------------------------------------------- the inputs
@dataclass
class ExperimentSetup:
    """Inputs of one dataset's experiments with one estimator.

    ``detections``: the estimator's per-frame estimates, one CSV per measurement seed (``seeds``; None where
    unknown); the first tunes. ``models``: motion models (``const-pose``, ``const-velocity``) with their
    ``variants``; ``main``: the one whose recall-oriented variant the short horizon uses. ``n_tune``: the first
    scenes tune; ``score_scenes``: the scored ones (default: all the others; never a tuning scene)."""

    name: str
    dataset: Path
    detections: tuple[Path, ...]
    models: tuple[str, ...] = ("const-pose",)
    variants: dict[str, tuple[dict, ...]] = field(default_factory=dict)  # model -> variants (default: ({},))
    main: str = ""
    estimator: str = "cosypose"
    seeds: tuple[int | None, ...] = ()
    n_tune: int = 3
    score_scenes: tuple[int, ...] | None = None
    fit_covariance: bool = False  # also try the chosen variants with the covariance fitted on the tuning scenes
    measure_commands: tuple[str, ...] = ()  # how each seed's CSV was made (printed with the reproduction commands)

    def __post_init__(self) -> None:
        self.dataset = Path(self.dataset)
        if isinstance(self.detections, (str, Path)):
            self.detections = (self.detections,)
        self.detections = tuple(Path(d) for d in self.detections)
        if not self.seeds:
            self.seeds = tuple(_sidecar_seed(d) for d in self.detections)
        if len(self.seeds) != len(self.detections):
            raise UserError(f"{self.name}: {len(self.detections)} detection files but {len(self.seeds)} seeds")

    def variants_of(self, model: str) -> tuple[dict, ...]:
        return self.variants.get(model) or ({},)

    @property
    def main_model(self) -> str:
        return self.main or self.models[0]

    @property
    def tag(self) -> str:
        """File-name prefix of this estimator and dataset: ``{estimator}_{dataset}``."""
        return f"{self.estimator}_{self.name}"


def _sidecar_seed(detections: Path) -> int | None:
    side = sidecar_path(detections)
    if side.is_file():
        return (read_sidecar(side).sim or {}).get("seed")
    return None


def input_seeds(setup: ExperimentSetup) -> dict:
    """The seeds the inputs were made with, where they say: the dataset's (``dataset_config.yaml``) and the
    simulated estimates' (``sim.seed`` of each sidecar); ``None`` where unknown (e.g. a real estimator)."""
    import yaml

    out: dict = {"dataset": None, "measurements": list(setup.seeds)}
    cfg = Path(setup.dataset) / "dataset_config.yaml"
    if cfg.is_file():
        out["dataset"] = (yaml.safe_load(cfg.read_text()) or {}).get("seed")
    return out


def split_scenes(dataset: Path, n_tune: int, score_scenes: Sequence[int] | None = None
                 ) -> tuple[list[int], list[int]]:
    """(tuning scenes: the first ``n_tune``, scored scenes: ``score_scenes`` or all the others). UserError when
    no scene is left to score or the scored scenes include a tuning scene: a row scored on the scenes its
    operating point was chosen on would be optimistic."""
    from posebop.layout import DatasetLayout

    scenes = DatasetLayout(Path(dataset)).scene_ids()
    if not scenes:
        raise UserError(f"{dataset}: no scenes")
    tune = scenes[:n_tune]
    score = sorted(score_scenes) if score_scenes is not None else scenes[n_tune:]
    missing = sorted(set(score) - set(scenes))
    if missing:
        raise UserError(f"{dataset}: no scene(s) {missing} to score (has {scenes})")
    overlap = sorted(set(tune) & set(score))
    if overlap:
        raise UserError(f"{dataset}: scoring scenes {overlap} are tuning scenes (the first {n_tune}); score on "
                        "held-out scenes only")
    if not score:
        raise UserError(f"{dataset}: {len(scenes)} scene(s) and {n_tune} tuning scene(s) leave no scene to score")
    return tune, score


def _radius(dataset: Path) -> dict[int, float]:
    from posebop.layout import DatasetLayout

    infos = read_models_info(DatasetLayout(dataset).models_dir / "models_info.json")
    return {i: m.bounding_sphere_radius for i, m in infos.items()}


def fitted_covariance(setup: ExperimentSetup, scene_ids: Sequence[int]) -> dict:
    """The paper's sigma(n_px) = a exp(-b n_px) fitted to this estimator's errors on ``scene_ids`` (as the paper
    fitted it on HOPE-Video; ``tracker fit-covariance``), as a ``covariance`` section."""
    from tracker.fit_covariance import fit_errors, matched_errors

    fit = fit_errors(matched_errors(setup.dataset, setup.detections[0], scene_ids=list(scene_ids)))
    c = fit.config()
    return {k: float(f"{getattr(c, k):.4g}") for k in ("xy_a", "xy_b", "z_a", "z_b", "rot_a", "rot_b")}


# ----------------------------------------------------------------------------------------- tracker runs
def _track(job: tuple) -> tuple[str, int, float, float]:
    """One ``run_dataset`` call (a worker process's job): (h5 path, frames, seconds, update median ms)."""
    from tracker.offline import run_dataset

    dataset, detections, cfg, csv, scene_ids = job
    t0 = time.perf_counter()
    s = run_dataset(dataset, detections, cfg, csv, scene_ids=list(scene_ids))
    med = float(np.median(s.update_times)) * 1e3 if s.update_times else float("nan")
    return str(Path(csv).with_suffix(".h5")), s.frames, time.perf_counter() - t0, med


def run_configs(dataset: Path, jobs: Sequence[tuple[str, Path, TrackerConfig]], out_dir: Path,
                scene_ids: Sequence[int], workers: int | Engine, log: Callable[[str], None],
                progress: Progress | None = None) -> dict[str, Path]:
    """Track ``scene_ids`` with each ``(tag, detections, config)``, one run per engine task (``workers``: local
    processes, or an engine, whose workers write the runs into ``out_dir``, so they must see it);
    returns tag -> HDF5 of the run (``run_dataset``'s trajectories and covariances). ``progress(runs done,
    runs)`` after each run of this batch."""
    out_dir.mkdir(parents=True, exist_ok=True)
    args = [(Path(dataset), Path(det), cfg, out_dir / f"{tag}_{Path(dataset).name}-test.csv", tuple(scene_ids))
            for tag, det, cfg in jobs]
    engine = as_engine(workers)
    engine.check_shared(out_dir)
    finished = 0

    def one_done(*_) -> None:
        nonlocal finished
        finished += 1
        if progress is not None:
            progress(finished, len(args))

    done = engine.map(_track, args, env=thread_env(1), label=lambda a: f"tracker run {Path(a[3]).stem}",
                      on_done=one_done)
    out = {}
    for (tag, _, _), (h5, frames, secs, med) in zip(jobs, done, strict=True):
        log(f"  {tag}: {frames} frames of scenes {list(scene_ids)} tracked in {secs:.1f} s (update median "
            f"{med:.2f} ms)")
        out[tag] = Path(h5)
    return out


def _run_key(cfg: TrackerConfig) -> str:
    """What a run depends on: the config without its output thresholds (they are re-applied afterwards)."""
    d = cfg.to_dict()
    d.pop("name")
    d["output"] = {k: v for k, v in d["output"].items() if k not in ("tau_t", "tau_r", "min_meas")}
    return json.dumps(d, sort_keys=True)


# ------------------------------------------------------------------------------------------------ tuning
def tune_dataset(setup: ExperimentSetup, out_dir: Path, workers: int = 2,
                 log: Callable[[str], None] = print, progress: Progress | None = None) -> dict:
    """Choose the operating points on the tuning scenes of the first detections: every motion model's variants
    tracked there, their sweeps pooled, the paper's rule; then the short horizon with the main model's
    recall-oriented variant, its own sweep and the recall-oriented rule. Returns the rows (the full config of
    each, the rule's outcome), the sweeps and the runs."""
    tune, score = split_scenes(setup.dataset, setup.n_tune, setup.score_scenes)
    radius = _radius(setup.dataset)
    det0 = setup.detections[0]
    log(f"{setup.tag}: tuning on scenes {tune} of {det0}, scoring on {score}")
    groups: dict[str, list[dict]] = {m: list(setup.variants_of(m)) for m in setup.models}

    def config_of(group: str, change: dict) -> TrackerConfig:
        if group == SHORT:
            return short_horizon_config(apply_changes(base_config(setup.main_model), change))
        return apply_changes(base_config(group), change)

    result: dict = {"dataset": setup.name, "estimator": setup.estimator, "tune_scenes": tune, "test_scenes": score,
                    "sweeps": {}, "variants": {g: [] for g in [*groups, SHORT]}, "runs_tune": {}, "rows": []}
    per_frame, _ = read_results(det0, strict=False)

    def try_variants(pairs: list[tuple[str, int]], first: bool) -> tuple[float, float] | None:
        jobs = [(f"{g}_v{vi}", det0, config_of(g, groups[g][vi])) for g, vi in pairs]
        h5s = run_configs(setup.dataset, jobs, out_dir / "runs" / "tune", tune, workers, log, progress)
        outputs = [TrackOutputs.from_h5(h5s[tag]) for tag, _, _ in jobs]
        extra = [("per-frame", per_frame)] if first else []
        points, extra_scores = sweeps(setup.dataset, outputs, radius, tune, workers, extra)
        for (g, vi), pts, (tag, _, _) in zip(pairs, points, jobs, strict=True):
            result["runs_tune"][tag] = str(h5s[tag])
            result["variants"][g].append({"index": vi, "change": groups[g][vi], "label": variant_label(groups[g][vi]),
                                          "points": [dataclasses.asdict(p) for p in pts]})
        return extra_scores[0] if first else None

    t0 = time.perf_counter()
    pf_tune = try_variants([(g, vi) for g, vs in groups.items() for vi in range(len(vs))], True)
    result["per_frame_tune"] = {"recall": pf_tune[0], "precision": pf_tune[1]}
    log(f"  per-frame on the tuning scenes: recall {pf_tune[0]:.3f} precision {pf_tune[1]:.3f}")

    def pooled_choice(g: str) -> tuple[dict[str, OperatingPoint], dict[str, int]]:
        pooled = [(v["index"], OperatingPoint(**p)) for v in result["variants"][g] for p in v["points"]]
        chosen = choose([p for _, p in pooled], pf_tune)
        return chosen, {k: next(vi for vi, p in pooled if p is op) for k, op in chosen.items()}

    if setup.fit_covariance:
        # second round: the chosen variants with the measurement covariance fitted to this estimator
        fitted = fitted_covariance(setup, tune)
        result["fitted_covariance"] = fitted
        log(f"  measurement covariance fitted on the tuning scenes: {fitted}")
        again = []
        for g in groups:
            for vi in sorted(set(pooled_choice(g)[1].values())):
                groups[g].append({**groups[g][vi], "covariance": fitted})
                again.append((g, len(groups[g]) - 1))
        try_variants(again, False)
    # the short horizon: the main model's recall-oriented variant on the last frames, thresholds of its own
    groups[SHORT] = [groups[setup.main_model][pooled_choice(setup.main_model)[1]["recall"]]]
    try_variants([(SHORT, 0)], False)
    for g in groups:
        chosen, which = pooled_choice(g)
        result["sweeps"][g] = [p for v in result["variants"][g] for p in v["points"]]
        for kind in (("recall",) if g == SHORT else KINDS):
            op, vi = chosen[kind], which[kind]
            met = meets_rule(kind, op, pf_tune)
            cfg = with_output(config_of(g, groups[g][vi]), op.tau_t, op.tau_r, op.min_meas)
            tag = SHORT if g == SHORT else f"{g}-{kind}"
            label = SHORT if g == SHORT else f"{g} ({kind})"
            result["rows"].append({
                "tag": tag, "label": label, "group": g, "kind": kind, "variant": vi, "change": groups[g][vi],
                "variant_label": variant_label(groups[g][vi]), "config": _config_dict(cfg),
                "tuning": {"recall": op.recall, "precision": op.precision}, "met": met,
                "fallback": None if met else fallback_text(kind, pf_tune)})
            log(f"  {label}: [{variant_label(groups[g][vi])}] tau_t {op.tau_t:.3g} tau_r {op.tau_r:.3g} min_meas "
                f"{op.min_meas} (tuning: "
                f"recall {op.recall:.3f} precision {op.precision:.3f}{'' if met else '; rule not met'})")
    result["seconds"] = time.perf_counter() - t0
    return result


def _config_dict(cfg: TrackerConfig) -> dict:
    d = cfg.to_dict()
    d.pop("name")
    return d


def row_config(row: dict) -> TrackerConfig:
    """The full tracker configuration of a tuned row."""
    from tracker.config import merge

    return merge(TrackerConfig(name=row["tag"]), row["config"], f"row {row['tag']}")


# ------------------------------------------------------------------------------------------------ scoring
def _csv_name(tag: str, dataset: str) -> str:
    """BOP results file name for a row (method names have no '_' or '-')."""
    return f"{tag.replace('-', '').replace('_', '')}_{dataset}-test.csv"


def score_seeds(setup: ExperimentSetup, tuning: dict, out_dir: Path, workers: int = 2,
                log: Callable[[str], None] = print, progress: Progress | None = None) -> dict:
    """Every row of ``tuning`` at every measurement seed on the scoring scenes: each distinct chosen
    configuration tracked once per seed, re-thresholded per row, written as the BOP CSV ``tracker run`` would
    write (``rows/seed{i}/``) and scored from that file, with the seed's per-frame estimates."""
    score = tuning["test_scenes"]
    radius = _radius(setup.dataset)
    rows = tuning["rows"]
    keys: dict[str, int] = {}
    for r in rows:
        keys.setdefault(_run_key(row_config(r)), len(keys))
    jobs = []
    for si, det in enumerate(setup.detections):
        for r in rows:
            k = keys[_run_key(row_config(r))]
            tag = f"s{si}_r{k}"
            if all(j[0] != tag for j in jobs):
                jobs.append((tag, det, row_config(r)))
    t0 = time.perf_counter()
    h5s = run_configs(setup.dataset, jobs, out_dir / "runs" / "score", score, workers, log, progress)
    items: list = []
    for si, det in enumerate(setup.detections):
        folder = out_dir / "rows" / f"seed{si}"
        folder.mkdir(parents=True, exist_ok=True)
        items.append(det)
        outputs: dict[int, TrackOutputs] = {}
        for r in rows:
            k = keys[_run_key(row_config(r))]
            if k not in outputs:
                outputs[k] = TrackOutputs.from_h5(h5s[f"s{si}_r{k}"])
            csv = folder / _csv_name(r["tag"], setup.name)
            write_results(csv, outputs[k].estimates_of(row_config(r), radius))
            items.append(csv)
    scores = recall_precision(setup.dataset, items, score, workers)
    per_seed = []
    n = len(rows) + 1
    for si in range(len(setup.detections)):
        part = scores[si * n:(si + 1) * n]
        seed_scores = {"per-frame": {"recall": part[0][0], "precision": part[0][1]}}
        for r, (rec, prec) in zip(rows, part[1:], strict=True):
            seed_scores[r["tag"]] = {"recall": rec, "precision": prec}
        per_seed.append(seed_scores)
    csvs = {r["tag"]: str(out_dir / "rows" / "seed0" / _csv_name(r["tag"], setup.name)) for r in rows}
    runs = {r["tag"]: str(h5s[f"s0_r{keys[_run_key(row_config(r))]}"]) for r in rows}
    log(f"  {len(rows)} rows x {len(setup.detections)} seed(s) scored on scenes {score} in "
        f"{time.perf_counter() - t0:.1f} s")
    return {"per_seed": per_seed, "csv": csvs, "runs": runs}


def mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (n - 1; None for a single value)."""
    v = np.asarray(values, dtype=float)
    return float(v.mean()), (float(v.std(ddof=1)) if len(v) > 1 else None)


def summarize(per_seed: Sequence[dict]) -> dict:
    """``{row: {recall, precision, recall_std, precision_std, n}}`` over the seeds' scores."""
    out = {}
    for name in per_seed[0]:
        d: dict = {"n": len(per_seed)}
        for m in ("recall", "precision"):
            d[m], d[f"{m}_std"] = mean_std([s[name][m] for s in per_seed])
        out[name] = d
    return out


# ------------------------------------------------------------------------------------------ tuned configs
def tuned_path(out_dir: Path, setup_tag: str, row_tag: str) -> Path:
    return Path(out_dir) / "tuned" / f"{setup_tag}_{row_tag}.yaml"


def _tuned_header(setup: ExperimentSetup, tuning: dict, row: dict, seeds: dict) -> list[str]:
    pf = tuning["per_frame_tune"]
    rule = ("the highest recall with precision >= the per-frame precision" if row["kind"] == "recall"
            else "the highest precision with recall >= the per-frame recall")
    base = f"authors-{setup.main_model if row['group'] == SHORT else row['group']}-recall"
    window = (" Window: 3 states, older ones forgotten (not marginalised), a track unseen for 0.1 s dropped "
              "(research.experiments.SHORT_HORIZON)." if row["group"] == SHORT else "")
    outcome = "met" if row["met"] else f"NOT MET ({row['fallback']})"
    c = row["config"]["output"]
    return [
        f"{row['label']}, tuned on {setup.name} with {setup.estimator} estimates (python -m research).",
        f"Source: `python -m research` (make experiments) on {setup.name} (dataset seed {seeds['dataset']}) with "
        f"{setup.estimator} estimates (measurement seed {setup.seeds[0]}, {setup.detections[0].name}), tuning scenes "
        f"{tuning['tune_scenes']} (per-frame recall {pf['recall']:.4f}, precision {pf['precision']:.4f} there); "
        f"rule {row['kind']}-oriented ({rule}): {outcome}.{window} Values: preset {base} with motion variant "
        f"[{row['variant_label']}] and the sweep's thresholds tau_t {c['tau_t']:.3g} m^3, tau_r {c['tau_r']:.3g} "
        f"rad^3, output from measurement {max(c.get('min_meas', 0), 1)} on (tuning recall "
        f"{row['tuning']['recall']:.4f}, precision {row['tuning']['precision']:.4f}). Scored on "
        f"scenes {tuning['test_scenes']}: results/experiments.md.",
        "Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv",
    ]


def write_tuned(setup: ExperimentSetup, tuning: dict, out_dir: Path, seeds: dict, out_dir_text: str | None = None
                ) -> list[Path]:
    """``out_dir/tuned/{estimator}_{dataset}_{row}.yaml`` for every row: the full config with a header saying
    where its values came from (no date: a rerun on the same inputs writes the same bytes)."""
    shipped = {v: k for k, v in SHIPPED_TUNED.items()}
    paths = []
    for row in tuning["rows"]:
        p = tuned_path(out_dir, setup.tag, row["tag"])
        header = _tuned_header(setup, tuning, row, seeds)
        where = f"File: {Path(out_dir_text or out_dir) / 'tuned' / p.name}"
        if p.stem in shipped:
            where += f"; the shipped preset {shipped[p.stem]} is a copy of it (copied by hand after a run)."
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(config_yaml(row_config(row), [*header[:-1], where, header[-1]]))
        paths.append(p)
    return paths


def stale_presets(tuned: Sequence[Path]) -> list[tuple[str, Path]]:
    """Shipped presets (``SHIPPED_TUNED``) whose row is among the ``tuned`` files but that hold another config:
    (preset, file) pairs to copy by hand."""
    from tracker.config import load_config

    by_name = {Path(p).stem: Path(p) for p in tuned}
    return [(name, by_name[src]) for name, src in SHIPPED_TUNED.items()
            if src in by_name and _config_dict(load_preset(name)) != _config_dict(load_config(by_name[src]))]


def shipped_preset_for(cfg: TrackerConfig) -> str | None:
    """The shipped preset whose config equals ``cfg`` (names aside), if any."""
    want = _config_dict(cfg)
    for name in preset_names():
        if _config_dict(load_preset(name)) == want:
            return name
    return None


# ------------------------------------------------------------------------------------------ the report
def _cell(v: dict | None, metric: str) -> str:
    if not v:
        return "-"
    sd = v.get(f"{metric}_std")
    return f"{v[metric]:.3f}" + (f" \u00b1 {sd:.3f}" if sd is not None else "")


def markdown_table(results: Sequence[dict], key: str = "table") -> str:
    """The paper's main table: rows = (estimator, method), columns = recall / precision per dataset; cells
    mean +- std over seeds where there are several; the operating-point marker where the rule was not met."""
    datasets: list[str] = []
    names: list[tuple[str, str]] = []
    for r in results:
        if r["dataset"] not in datasets:
            datasets.append(r["dataset"])
        for n in r[key]:
            if (r.get("estimator", ""), n) not in names:
                names.append((r.get("estimator", ""), n))
    by = {(r.get("estimator", ""), r["dataset"]): r for r in results}
    head = "| estimates | method | " + " | ".join(f"{d} recall | {d} precision" for d in datasets) + " |"
    lines = [head, "|---|---|" + "---|---|" * len(datasets)]
    for est, n in names:
        cells, marked = [], False
        for d in datasets:
            r = by.get((est, d))
            v = r[key].get(n) if r else None
            cells += [_cell(v, "recall"), _cell(v, "precision")]
            marked |= bool(r and any(row["label"] == n and not row["met"] for row in r.get("rows", [])))
        lines.append(f"| {est} | {n}{' ' + MARK if marked else ''} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _reproduce_lines(r: dict, out_dir_text: str) -> list[str]:
    setup = r["_setup"]
    score = r["test_scenes"]
    scenes = ",".join(map(str, score))  # the one --scenes syntax of every command
    det = setup.detections[0]
    lines = [f"### {setup.estimator} on {setup.name} (seed {setup.seeds[0]})", ""]
    if setup.measure_commands:
        lines += ["```", setup.measure_commands[0], "```", ""]
    seed0 = r["per_seed"][0]
    lines.append(f"- per-frame: recall {seed0['per-frame']['recall']:.4f}, precision "
                 f"{seed0['per-frame']['precision']:.4f}: `tracker eval {setup.dataset} {det} --scenes {scenes} "
                 "--breakdown none`")
    for row in r["rows"]:
        tuned = Path(out_dir_text) / "tuned" / f"{setup.tag}_{row['tag']}.yaml"
        preset = shipped_preset_for(row_config(row))
        how = f"--preset {preset}" if preset else f"--config {tuned}"
        out = Path(str(setup.dataset)).parent / "tracked" / _csv_name(f"{setup.estimator}{row['tag']}", setup.name)
        s = seed0[row["tag"]]
        lines.append(f"- {row['label']}{' ' + MARK if not row['met'] else ''}: recall {s['recall']:.4f}, precision "
                     f"{s['precision']:.4f}: `tracker run {setup.dataset} --detections {det} {how} --scenes "
                     f"{scenes} --out {out}` then `tracker eval {setup.dataset} {out} --scenes {scenes} "
                     "--breakdown none`" + (f" ({tuned} is the same config)" if preset else ""))
    return lines + [""]


def write_report(results: Sequence[dict], out_dir: Path, commands: Sequence[str], out_dir_text: str | None = None
                 ) -> Path:
    """``out_dir/experiments.md`` and ``.json`` (no timings or dates: a rerun on the same inputs writes the same
    bytes). ``out_dir_text``: how to print ``out_dir`` in commands (as the user gave it)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    out_text = out_dir_text or str(out_dir)
    stored = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    (out_dir / "experiments.json").write_text(json.dumps(stored, indent=1, default=_jsonable) + "\n")
    seeds = sorted({len(r["per_seed"]) for r in results})
    text = ["# Experiments", "", "Produced by:", "", "```", *commands, "```", "",
            "## Main table", "",
            f"Mean \u00b1 sample standard deviation over {'/'.join(map(str, seeds))} measurement seed(s) of the "
            "per-frame estimates (the rows' configurations chosen on the first seed's tuning scenes, re-run "
            "unchanged on the others); every row scored on the held-out scenes below. "
            f"{MARK}: the operating-point rule could not be met (see the notes). The \u00b1 figures are over "
            "measurement seeds (the simulated estimator's randomness), not a bootstrap over scenes; the datasets are "
            "one dataset seed each, so they do not include the spread of scene draws.", "",
            markdown_table(results), ""]
    notes = []
    for r in results:
        for row in r["rows"]:
            if not row["met"]:
                notes.append(f"- {MARK} {r['estimator']}, {r['dataset']}, {row['label']}: {row['fallback']} "
                             f"(tuning recall {row['tuning']['recall']:.3f}, precision "
                             f"{row['tuning']['precision']:.3f}).")
    if notes:
        text += ["Rows where the rule fell back:", "", *notes, ""]
    from research.holdout import holdout_markdown

    text += holdout_markdown(results)
    others = [e for e in dict.fromkeys(r["estimator"] for r in results) if e != "cosypose"]
    text += [
        "The tracker's measurement covariance model (translation sigmas across / along the camera-to-object ray "
        "in the frame C', rotation isotropic, sigma(n_px) = a exp(-b n_px)) is the model the simulator draws the "
        "default profile's (`cosypose`) errors from: on those rows the tracker knows the form of its input's "
        "noise by construction. " + (
            f"The rows of {', '.join(f'`{e}`' for e in others)} show it on errors of another kind" + (
                " (`cosypose-misspecified`: errors in the camera frame, heavy-tailed, sigma not of that form, at "
                "the same per-frame recall and precision)" if "cosypose-misspecified" in others else "") + "."
            if others else
            "No other estimator in this run (`cosypose-misspecified` is used where `synth measure` bundles it)."),
        ""]
    text += ["## Operating points", ""]
    for r in results:
        seeds_in = r.get("seeds") or {}
        text.append(f"{r['estimator']} on {r['dataset']} (dataset seed {seeds_in.get('dataset')}, measurement seeds "
                    f"{seeds_in.get('measurements')}): chosen on scenes {r['tune_scenes']} of the first seed, scored "
                    f"on {r['test_scenes']}; per-frame on the tuning scenes: recall "
                    f"{r['per_frame_tune']['recall']:.3f}, precision {r['per_frame_tune']['precision']:.3f}.")
        for row in r["rows"]:
            c = row["config"]["output"]
            text.append(f"- {row['label']}{' ' + MARK if not row['met'] else ''}: [{row['variant_label']}] tau_t "
                        f"{c['tau_t']:.3g}, tau_r {c['tau_r']:.3g}, min_meas {c.get('min_meas', 0)} (tuning recall "
                        f"{row['tuning']['recall']:.3f}, "
                        f"precision {row['tuning']['precision']:.3f}): "
                        f"`{Path(out_text) / 'tuned' / (r['estimator'] + '_' + r['dataset'] + '_' + row['tag'])}.yaml`")
        text.append("")
    text += ["## Reproduce a row", "",
             "Each row's first-seed value from shipped files (a shipped preset where one holds the same config, "
             "else the tuned config that `make experiments` wrote); the tracker on the scoring scenes only gives "
             "the same per-scene output as on all scenes. The other seeds: the same commands on "
             "`synth measure ... --seed S` output.", ""]
    for r in results:
        text += _reproduce_lines(r, out_text)
    text += ["Scores: BOP AR (mean recall over VSD, MSSD, MSPD and their thresholds) and precision (matched / "
             "submitted estimates, same errors and thresholds), every frame, GT instances with visib_fract >= 0.05. "
             "Variants in brackets are the motion-model changes the rule chose (`authors` = none: the "
             "authors' values). Figures in `figures/`: PR fronts of the sweeps on the tuning scenes with the chosen "
             "points (`*_pr.png`), overlays of the first scored scene (per-frame estimates red, tracker green), and "
             "the figure-1 plot (`*_figure1.png`). What limits the dynamic results: `dynamic_analysis.md`.", ""]
    path = out_dir / "experiments.md"
    path.write_text("\n".join(text))
    return path


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    raise TypeError(type(x))


# ----------------------------------------------------------------------------------------------- ablation
ABLATION = {
    "paper model (decoupled, n_px-dependent, C')": {},
    "isotropic translation": {"translation": "isotropic"},
    "constant sigmas (no n_px dependence)": {"pixel_dependent": False},
    "camera frame instead of C'": {"frame": "camera"},
}


def run_ablation(setup: ExperimentSetup, tuning: dict, scored: dict, out_dir: Path, workers: int = 2,
                 log: Callable[[str], None] = print, progress: Progress | None = None) -> dict:
    """The covariance-model ablation on the first seed: the main model's recall-oriented configuration with each
    covariance variant, tuned (both rules) on the tuning scenes and scored on the others. The paper model reuses
    the tuning run and the scoring run of that configuration."""
    tune, score = tuning["tune_scenes"], tuning["test_scenes"]
    radius = _radius(setup.dataset)
    main = next(r for r in tuning["rows"] if r["tag"] == f"{setup.main_model}-recall")
    base = row_config(main)
    det0 = setup.detections[0]
    pf = (tuning["per_frame_tune"]["recall"], tuning["per_frame_tune"]["precision"])
    jobs = [(f"ablation{i}", det0, dataclasses.replace(base, covariance=dataclasses.replace(base.covariance, **ch)))
            for i, ch in enumerate(ABLATION.values()) if ch]
    h5s = run_configs(setup.dataset, jobs, out_dir / "runs" / "ablation", [*tune, *score], workers, log, progress)
    paper = [Path(tuning["runs_tune"][f"{main['group']}_v{main['variant']}"]), Path(scored["runs"][main["tag"]])]
    outputs = [TrackOutputs.from_h5(paper if not ch else h5s[f"ablation{i}"]) for i, ch in enumerate(ABLATION.values())]
    new_points, _ = sweeps(setup.dataset, outputs[1:], radius, tune, workers)
    # the paper model's sweep is the tuning's: same run, same scenes
    paper_points = next(v["points"] for v in tuning["variants"][main["group"]] if v["index"] == main["variant"])
    points = [[OperatingPoint(**p) for p in paper_points], *new_points]
    items, chosen, names = [], {}, []
    folder = out_dir / "rows" / "ablation"
    folder.mkdir(parents=True, exist_ok=True)
    for i, (label, pts, outs) in enumerate(zip(ABLATION, points, outputs, strict=True)):
        for kind, op in choose(pts, pf).items():
            name = f"{label} ({kind})"
            chosen[name] = {**dataclasses.asdict(op), "met": meets_rule(kind, op, pf)}
            csv = folder / _csv_name(f"ablation{i}{kind}", setup.name)
            write_results(csv, outs.estimates(op.tau_t, op.tau_r, radius, min_meas=op.min_meas))
            items.append(csv)
            names.append(name)
    scores = recall_precision(setup.dataset, items, score, workers)
    return {"dataset": setup.name, "estimator": setup.estimator, "model": setup.main_model,
            "variant": main["variant_label"], "tune_scenes": tune, "test_scenes": score, "chosen": chosen,
            "table": {n: {"recall": r, "precision": p} for n, (r, p) in zip(names, scores, strict=True)},
            "rows": [{"label": n, "met": chosen[n]["met"]} for n in names]}


# ----------------------------------------------------------------------------------------------- pictures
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


# -------------------------------------------------------------------------------------------------- cache
def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _tuning_key(setup: ExperimentSetup) -> dict:
    """What a tuning depends on: the first detections' and the ground truth's contents (re-measuring with the
    same seed keeps the cache), the authors' presets, the variants, the split and the grid."""
    gt = sorted(Path(setup.dataset).glob("test/*/scene_gt*.json"))
    return {"detections": _sha(setup.detections[0]), "gt": [[f.parent.name + "/" + f.name, _sha(f)] for f in gt],
            "models": {m: base_config(m).to_dict() for m in setup.models}, "main": setup.main_model,
            "short_horizon": SHORT_HORIZON, "variants": {m: list(setup.variants_of(m)) for m in setup.models},
            "n_tune": setup.n_tune, "score_scenes": setup.score_scenes, "fit_covariance": setup.fit_covariance,
            "grid": [TAU_T_GRID, TAU_R_GRID, MIN_MEAS_GRID]}


def _scoring_key(setup: ExperimentSetup, tuning: dict) -> dict:
    return {"rows": [r["config"] for r in tuning["rows"]], "scenes": tuning["test_scenes"],
            "detections": [_sha(d) for d in setup.detections], "tuning": _tuning_key(setup)}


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


# ---------------------------------------------------------------------------------------- measurements
def default_profiles() -> list[str]:
    """``cosypose`` and, where it is bundled, ``cosypose-misspecified``."""
    from synth.measure import profile_names

    return ["cosypose"] + [p for p in ("cosypose-misspecified",) if p in profile_names()]


def measure(dataset: Path, profile: str, seeds: Sequence[int], out_dir: Path, log: Callable[[str], None] = print
            ) -> tuple[list[Path], list[str]]:
    """``synth measure`` of ``dataset`` with ``profile`` for each seed (seed ``seeds[0]`` into ``out_dir``, the
    others into ``out_dir/seed{S}``): the CSVs and the equivalent commands."""
    from synth.measure import load_profile, measure_dataset

    prof = load_profile(profile)
    csvs, cmds = [], []
    for s in seeds:
        folder = Path(out_dir) if s == seeds[0] else Path(out_dir) / f"seed{s}"
        t0 = time.perf_counter()
        rep = measure_dataset(Path(dataset), prof, folder, seed=s, progress=False)
        log(f"  measured {Path(dataset).name} with {profile} (seed {s}) in {time.perf_counter() - t0:.1f} s: {rep.csv}")
        csvs.append(rep.csv)
        cmds.append(f"synth measure {dataset} --profile {profile} --seed {s} --out {folder}")
    return csvs, cmds


# ------------------------------------------------------------------------------------------------- driver
def dataset_setup(kind: str, dataset: Path, detections: Sequence[Path], estimator: str, n_tune: int = 3,
                  seeds: Sequence[int | None] = (), fit_covariance: bool = False,
                  measure_commands: Sequence[str] = (), score_scenes: Sequence[int] | None = None) -> ExperimentSetup:
    """The paper's setup of a ``static`` (constant pose and constant velocity; the short horizon on constant
    pose) or ``dynamic`` (constant velocity) dataset."""
    if kind == "static":
        models, variants = ("const-pose", "const-velocity"), {"const-pose": POSE_VARIANTS,
                                                             "const-velocity": STATIC_VELOCITY_VARIANTS}
    else:
        models, variants = ("const-velocity",), {"const-velocity": VELOCITY_VARIANTS}
    return ExperimentSetup(Path(dataset).name, Path(dataset), tuple(detections), models, variants, models[0],
                           estimator, tuple(seeds), n_tune, tuple(score_scenes) if score_scenes else None,
                           fit_covariance, tuple(measure_commands))


def chosen_variants_of(tuning: dict) -> dict[str, tuple[dict, ...]]:
    """Per motion model, the variants its rows use (each once, in row order)."""
    out: dict[str, list[dict]] = {}
    for row in tuning["rows"]:
        if row["group"] != SHORT and row["change"] not in out.setdefault(row["group"], []):
            out[row["group"]].append(row["change"])
    return {m: tuple(v) for m, v in out.items()}


def experiment_result(setup: ExperimentSetup, work: Path, workers: int = 2, log: Callable[[str], None] = print,
                      progress: Progress | None = None) -> dict:
    """Tuning (cached) and the seeds' scores (cached) of one setup, with the table (mean +- std over seeds)."""
    folder = Path(work) / setup.estimator / setup.name
    tuning = _cached(folder / "tuning.json", _tuning_key(setup),
                     lambda: tune_dataset(setup, folder, workers, log, progress), log)
    scored = _cached(folder / "scores.json", _scoring_key(setup, tuning),
                     lambda: score_seeds(setup, tuning, folder, workers, log, progress), log)
    table = summarize(scored["per_seed"])
    order = ["per-frame"] + [r["tag"] for r in tuning["rows"]]
    labels = {"per-frame": "per-frame", **{r["tag"]: r["label"] for r in tuning["rows"]}}
    return {**{k: v for k, v in tuning.items() if k != "seconds"}, "seeds": input_seeds(setup),
            "per_seed": scored["per_seed"], "table": {labels[t]: table[t] for t in order},
            "runs": scored["runs"], "csv": scored["csv"], "_setup": setup, "_scored": scored}


def _detections_of(pair: tuple) -> list[Path]:
    dets = pair[1]
    return [Path(dets)] if isinstance(dets, (str, Path)) else [Path(d) for d in dets or ()]


def run_experiments(static: tuple[Path, Sequence[Path]] | None, dynamic: tuple[Path, Sequence[Path]] | None,
                    out_dir: Path, workers: int | Engine = 2, n_tune: int = 3, ablation: bool = True,
                    video_dir: Path | None = None, commands: Sequence[str] = (),
                    log: Callable[[str], None] = print, fit_covariance: bool = False,
                    profiles: Sequence[str] | None = None, seeds: Sequence[int] = (0,),
                    measurements: Path | None = None, score_scenes: Sequence[int] | None = None,
                    out_dir_text: str | None = None, progress: Progress | None = None) -> Path:
    """Everything of the paper's evaluation for the given datasets; writes ``out_dir/experiments.md`` and
    ``.json``, ``out_dir/tuned/*.yaml``, ``out_dir/ablation.json`` and ``out_dir/figures/``; everything else
    (measurements, runs, row CSVs, videos, caches) under ``video_dir`` (default ``out_dir/work``).

    ``static`` / ``dynamic``: ``(dataset, detections)``. With detections (one CSV per seed, the first tunes) they
    are used as they are (one estimator, named by the first CSV's method); with ``detections`` empty the
    estimates are simulated: ``synth measure`` with each of ``profiles`` (default :func:`default_profiles`) and
    ``seeds`` into ``measurements`` (default ``work/measurements``). The first estimator also gets the pictures
    and the ablation. ``progress(runs done, runs)``: after each tracker run of a batch (a set of variants).
    """
    out_dir = Path(out_dir)
    work = Path(video_dir or out_dir / "work")
    t_start = time.perf_counter()
    setups: list[ExperimentSetup] = []
    for pair in (static, dynamic):
        if pair is not None:  # refuse a bad split or profile before any work
            split_scenes(Path(pair[0]), n_tune, score_scenes)
            if not _detections_of(pair):
                from synth.measure import load_profile

                for prof in profiles or default_profiles():
                    load_profile(prof)
    for kind, pair in (("static", static), ("dynamic", dynamic)):
        if pair is None:
            continue
        dataset, dets = Path(pair[0]), _detections_of(pair)
        if dets:
            name = dets[0].stem.split("_")[0]
            setups.append(dataset_setup(kind, dataset, dets, name, n_tune, fit_covariance=fit_covariance,
                                        score_scenes=score_scenes))
            continue
        for prof in profiles or default_profiles():
            csvs, cmds = measure(dataset, prof, list(seeds), Path(measurements or work / "measurements"), log)
            estimator = Path(prof).stem  # a bundled profile's name, or a profile file's stem
            setups.append(dataset_setup(kind, dataset, csvs, estimator, n_tune, list(seeds), fit_covariance, cmds,
                                        score_scenes))
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    results, ablations, written = [], [], []
    first = setups[0].estimator if setups else ""
    chosen_variants: dict[str, dict[str, tuple[dict, ...]]] = {}
    for setup in setups:
        t0 = time.perf_counter()
        if setup.estimator != first and setup.name in chosen_variants:
            setup.variants = chosen_variants[setup.name]  # the variants the first estimator's rule chose
        res = experiment_result(setup, work, workers, log, progress)
        if setup.estimator == first:
            chosen_variants[setup.name] = chosen_variants_of(res)
        results.append(res)
        written += write_tuned(setup, res, out_dir, res["seeds"], out_dir_text)
        suffix = "" if setup.estimator == first else f"_{setup.estimator}"
        figures(res, figs / f"{setup.name}{suffix}_pr.png")
        if setup.estimator == first:
            pictures(setup, res, res["_scored"], figs, work / setup.estimator / setup.name / "video")
            if ablation:
                folder = work / setup.estimator / setup.name
                ablations.append(_cached(
                    folder / "ablation.json", _scoring_key(setup, res),
                    lambda setup=setup, res=res, folder=folder: run_ablation(setup, res, res["_scored"], folder,
                                                                             workers, log, progress), log))
        log(f"{setup.tag}: done in {time.perf_counter() - t0:.1f} s")
    for name, src in stale_presets(written):
        log(f"note: the shipped preset {name} (a copy of an earlier {src.name}) differs from this run's {src}: "
            f"copy it over tracker/presets/{name}.yaml to ship these values")
    path = write_report(results, out_dir, commands, out_dir_text)
    if ablations:
        lines = ["", "## Covariance-model ablation", ""]
        for ab in ablations:
            lines.append(f"{ab['dataset']} ({ab['estimator']} estimates, first seed; {ab['model']} motion model "
                         f"[{ab['variant']}]; tuned on scenes {ab['tune_scenes']}, scored on {ab['test_scenes']}):")
            lines.append("")
            lines.append(markdown_table([ab]))
            lines.append("")
        if any(not row["met"] for ab in ablations for row in ab["rows"]):
            lines += [f"{MARK}: no operating point met the rule on the tuning scenes; the closest one is shown "
                      "(the highest precision for recall-oriented, the highest recall for precision-oriented).", ""]
        with open(path, "a") as fh:
            fh.write("\n".join(lines))
        (out_dir / "ablation.json").write_text(json.dumps(ablations, indent=1, default=_jsonable) + "\n")
    log(f"experiments done in {time.perf_counter() - t_start:.1f} s")
    return path
