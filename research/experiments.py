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
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from posebop.results import read_results, write_results
from posecore.cli import Progress
from posecore.engine import Engine, as_engine
from research.operating_point import KINDS, OperatingPoint, choose, fallback_text, meets_rule
from research.pictures import figures, pictures
from research.protocol import (
    SHORT,
    SHORT_HORIZON,
    ExperimentSetup,
    apply_changes,
    base_config,
    chosen_variants_of,
    config_dict,
    dataset_setup,
    default_profiles,
    fitted_covariance,
    input_seeds,
    measure,
    object_radii,
    row_config,
    row_csv_name,
    short_horizon_config,
    split_scenes,
    variant_label,
    with_output,
)
from research.sweep import MIN_MEAS_GRID, TAU_R_GRID, TAU_T_GRID, TrackOutputs, recall_precision, run_configs, sweeps
from research.tables import ablation_markdown, write_report
from research.writers import jsonable, stale_presets, write_tuned
from tracker.config import TrackerConfig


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
    radius = object_radii(setup.dataset)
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
                "variant_label": variant_label(groups[g][vi]), "config": config_dict(cfg),
                "tuning": {"recall": op.recall, "precision": op.precision}, "met": met,
                "fallback": None if met else fallback_text(kind, pf_tune)})
            log(f"  {label}: [{variant_label(groups[g][vi])}] tau_t {op.tau_t:.3g} tau_r {op.tau_r:.3g} min_meas "
                f"{op.min_meas} (tuning: "
                f"recall {op.recall:.3f} precision {op.precision:.3f}{'' if met else '; rule not met'})")
    result["seconds"] = time.perf_counter() - t0
    return result


# ------------------------------------------------------------------------------------------------ scoring
def score_seeds(setup: ExperimentSetup, tuning: dict, out_dir: Path, workers: int = 2,
                log: Callable[[str], None] = print, progress: Progress | None = None) -> dict:
    """Every row of ``tuning`` at every measurement seed on the scoring scenes: each distinct chosen
    configuration tracked once per seed, re-thresholded per row, written as the BOP CSV ``tracker run`` would
    write (``rows/seed{i}/``) and scored from that file, with the seed's per-frame estimates."""
    score = tuning["test_scenes"]
    radius = object_radii(setup.dataset)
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
            csv = folder / row_csv_name(r["tag"], setup.name)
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
    csvs = {r["tag"]: str(out_dir / "rows" / "seed0" / row_csv_name(r["tag"], setup.name)) for r in rows}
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
    radius = object_radii(setup.dataset)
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
            csv = folder / row_csv_name(f"ablation{i}{kind}", setup.name)
            write_results(csv, outs.estimates(op.tau_t, op.tau_r, radius, min_meas=op.min_meas))
            items.append(csv)
            names.append(name)
    scores = recall_precision(setup.dataset, items, score, workers)
    return {"dataset": setup.name, "estimator": setup.estimator, "model": setup.main_model,
            "variant": main["variant_label"], "tune_scenes": tune, "test_scenes": score, "chosen": chosen,
            "table": {n: {"recall": r, "precision": p} for n, (r, p) in zip(names, scores, strict=True)},
            "rows": [{"label": n, "met": chosen[n]["met"]} for n in names]}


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
    key = json.loads(json.dumps(key, default=jsonable))
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored.get("key") == key:
            log(f"{path}: inputs unchanged, reusing the stored result")
            return stored["result"]
    result = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"key": key, "result": result}, default=jsonable))
    tmp.replace(path)
    return result


# ------------------------------------------------------------------------------------------------- driver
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


def _run_setups(setups: Sequence[ExperimentSetup], first: str, work: Path, engine: Engine, ablation: bool,
                log: Callable[[str], None], progress: Progress | None) -> list[tuple[dict, dict | None, float]]:
    """Tuning, scores and (for the first estimator) the ablation of every setup: ``(result, ablation or None,
    seconds)`` in the setups' order. A dataset's setups run in order (its later estimators try the variants its
    first one chose); with workers in other processes the datasets run side by side, each in a thread that waits
    on the engine, so that one dataset's tasks fill the workers while the other's driver writes, reads and
    re-thresholds. The results do not depend on it: every task is a pure function of its inputs."""
    by_dataset: dict[str, list[int]] = {}
    for i, setup in enumerate(setups):
        by_dataset.setdefault(setup.name, []).append(i)
    out: list = [None] * len(setups)
    lock = threading.Lock()

    def one_dataset(indices: list[int], log: Callable[[str], None] = log) -> None:
        chosen: tuple | None = None
        for i in indices:
            setup = setups[i]
            t0 = time.perf_counter()
            if setup.estimator != first and chosen is not None:
                setup.variants = chosen  # the variants the first estimator's rule chose
            res = experiment_result(setup, work, engine, log, progress)
            abl = None
            if setup.estimator == first:
                chosen = chosen_variants_of(res)
                if ablation:
                    folder = work / setup.estimator / setup.name
                    abl = _cached(folder / "ablation.json", _scoring_key(setup, res),
                                  lambda setup=setup, res=res, folder=folder: run_ablation(
                                      setup, res, res["_scored"], folder, engine, log, progress), log)
            with lock:
                out[i] = (res, abl, time.perf_counter() - t0)

    groups = list(by_dataset.values())
    if len(groups) == 1 or not engine.runs_elsewhere:
        for g in groups:
            one_dataset(g)
        return out

    def tagged(name: str) -> Callable[[str], None]:  # the datasets' lines interleave: each says whose it is
        return lambda line: log(f"[{name}] {line.strip()}")

    with ThreadPoolExecutor(len(groups)) as pool:
        for f in [pool.submit(one_dataset, g, tagged(setups[g[0]].name)) for g in groups]:
            f.result()  # re-raises a dataset's error
    return out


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
                from synth.api import load_profile

                for prof in profiles or default_profiles():
                    load_profile(prof)
    engine = as_engine(workers)
    to_measure = [(Path(pair[0]), prof) for pair in (static, dynamic)
                  if pair is not None and not _detections_of(pair) for prof in profiles or default_profiles()]
    measured = iter(measure(to_measure, list(seeds),
                            Path(measurements or work / "measurements"), engine, log) if to_measure else [])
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
            csvs, cmds = next(measured)
            estimator = Path(prof).stem  # a bundled profile's name, or a profile file's stem
            setups.append(dataset_setup(kind, dataset, csvs, estimator, n_tune, list(seeds), fit_covariance, cmds,
                                        score_scenes))
    figs = out_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    first = setups[0].estimator if setups else ""
    done = _run_setups(setups, first, work, engine, ablation, log, progress)
    results, ablations, written = [], [], []
    for setup, (res, abl, secs) in zip(setups, done, strict=True):  # the outputs in the setups' order
        t0 = time.perf_counter()
        results.append(res)
        written += write_tuned(setup, res, out_dir, res["seeds"], out_dir_text)
        suffix = "" if setup.estimator == first else f"_{setup.estimator}"
        figures(res, figs / f"{setup.name}{suffix}_pr.png")
        if setup.estimator == first:
            pictures(setup, res, res["_scored"], figs, work / setup.estimator / setup.name / "video")
        if abl is not None:
            ablations.append(abl)
        log(f"{setup.tag}: done in {secs + time.perf_counter() - t0:.1f} s")
    for name, src in stale_presets(written):
        log(f"note: the shipped preset {name} (a copy of an earlier {src.name}) differs from this run's {src}: "
            f"copy it over tracker/presets/{name}.yaml to ship these values")
    path = write_report(results, out_dir, commands, out_dir_text)
    if ablations:
        with open(path, "a") as fh:
            fh.write("\n".join(ablation_markdown(ablations)))
        (out_dir / "ablation.json").write_text(json.dumps(ablations, indent=1, default=jsonable) + "\n")
    log(f"experiments done in {time.perf_counter() - t_start:.1f} s")
    return path
