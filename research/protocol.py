"""The experiment protocol's inputs: the motion-model variants tried and the configurations they start from,
one dataset's setup with one estimator (its estimates, seeds and tuning/scoring split), the simulated
estimates, and the configuration and results file of a tuned row."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from posebop.formats.sidecar import read_sidecar, sidecar_path
from posebop.models import read_models_info
from posecore.engine import Engine, as_engine, thread_env
from posecore.errors import UserError
from tracker.config import TrackerConfig, load_preset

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


def object_radii(dataset: Path) -> dict[int, float]:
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


def config_dict(cfg: TrackerConfig) -> dict:
    d = cfg.to_dict()
    d.pop("name")
    return d


def row_config(row: dict) -> TrackerConfig:
    """The full tracker configuration of a tuned row."""
    from tracker.config import merge

    return merge(TrackerConfig(name=row["tag"]), row["config"], f"row {row['tag']}")


def row_csv_name(tag: str, dataset: str) -> str:
    """BOP results file name for a row (method names have no '_' or '-')."""
    return f"{tag.replace('-', '').replace('_', '')}_{dataset}-test.csv"


# ---------------------------------------------------------------------------------------- measurements
def default_profiles() -> list[str]:
    """``cosypose`` and, where it is bundled, ``cosypose-misspecified``."""
    from synth.api import profile_names

    return ["cosypose"] + [p for p in ("cosypose-misspecified",) if p in profile_names()]


def _measure_one(job: tuple) -> tuple[str, float]:
    """One ``synth measure`` run (an engine task): (CSV, seconds)."""
    from synth.api import load_profile, measure_dataset

    dataset, profile, seed, folder = job
    t0 = time.perf_counter()
    rep = measure_dataset(Path(dataset), load_profile(profile), Path(folder), seed=seed, progress=False)
    return str(rep.csv), time.perf_counter() - t0


def measure(runs: Sequence[tuple[Path, str]], seeds: Sequence[int], out_dir: Path, workers: int | Engine = 1,
            log: Callable[[str], None] = print) -> list[tuple[list[Path], list[str]]]:
    """``synth measure`` of each ``(dataset, profile)`` of ``runs`` for each seed (seed ``seeds[0]`` into
    ``out_dir``, the others into ``out_dir/seed{S}``), the runs spread over ``workers`` (each seed's estimates are
    the same whatever process draws them): per run, the CSVs and the equivalent commands."""
    from synth.api import load_profile

    for _, profile in runs:
        load_profile(profile)  # a bad profile is refused before any work
    jobs = [(Path(dataset), profile, s, Path(out_dir) if s == seeds[0] else Path(out_dir) / f"seed{s}")
            for dataset, profile in runs for s in seeds]
    done = as_engine(workers).map(_measure_one, jobs, env=thread_env(1),
                                  label=lambda j: f"synth measure {Path(j[0]).name} {j[1]} seed {j[2]}")
    out = []
    for k in range(len(runs)):
        csvs, cmds = [], []
        for (dataset, profile, s, folder), (csv, secs) in zip(jobs[k * len(seeds):(k + 1) * len(seeds)],
                                                              done[k * len(seeds):(k + 1) * len(seeds)], strict=True):
            log(f"  measured {Path(dataset).name} with {profile} (seed {s}) in {secs:.1f} s: {csv}")
            csvs.append(Path(csv))
            cmds.append(f"synth measure {dataset} --profile {profile} --seed {s} --out {folder}")
        out.append((csvs, cmds))
    return out


# ------------------------------------------------------------------------------------- the paper's setups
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
