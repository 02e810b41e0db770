"""Both trackers on one dataset's estimates: runs kept under a key of their inputs, full output-threshold
sweeps (fronts), the published points and the project's shipped presets scored from their CSVs, and the
ablation's candidates swept on the tuning scenes."""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from posebop.results import Estimate
from posecore.errors import UserError
from research import oracle_ablation
from research.authors_tracker import (
    AUTHORS_PARAMS,
    AUTHORS_POINTS,
    CAMERA_COVARIANCE,
    CAMERAS,
    INTEGRATION_VARIANCE,
    AuthorsModules,
    AuthorsOutputs,
    run_authors,
    true_camera_poses,
)
from research.fronts import GRID, ProjectOutputs, front_gap, front_summary, sweep_points
from research.operating_point import OperatingPoint
from research.sweep import recall_precision

# ------------------------------------------------------------------------------------ the comparison
ALL = "project, presets and candidate"  # the front of the project's shipped presets and candidate together
# The project's shipped presets compared per motion model (their configs are swept, their thresholds scored)
PROJECT_PRESETS = {"const-pose": ("const-pose-recall", "const-pose-precision"),
                   "const-velocity": ("const-velocity-recall", "const-velocity-precision")}


def file_digest(*paths: Path) -> str:
    """Short content hash of files (what a cached run depends on)."""
    import hashlib

    h = hashlib.sha256()
    for p in paths:
        if Path(p).is_file():
            h.update(Path(p).read_bytes())
    return h.hexdigest()[:12]


def key_of(*parts: object) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:12]


def true_camera_detections(dataset: Path, detections: Path, out_dir: Path) -> Path:
    """A copy of ``detections`` whose sidecar carries the dataset's true camera poses (``scene_camera.json``)
    instead of the measured ones (pixel counts and times unchanged): the project's tracker given the camera
    input the authors' driver uses."""
    import shutil

    from posebop.formats.sidecar import Sidecar, SidecarFrames, read_sidecar, sidecar_path, write_sidecar

    side_in = sidecar_path(detections)
    if not side_in.is_file():
        raise UserError(f"{detections}: no sidecar {side_in.name} (the measured camera poses to replace)")
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"truecam_{Path(detections).name.split('_', 1)[-1]}"  # METHOD_DATASET-split.csv
    side = read_sidecar(side_in)
    frames = {}
    for sid, fr in side.frames.items():
        cams = true_camera_poses(dataset, sid)
        frames[sid] = SidecarFrames(fr.im_id, fr.t, np.stack([cams[int(i)] for i in fr.im_id]))
    shutil.copyfile(detections, out)
    write_sidecar(sidecar_path(out), Sidecar(side.n_px, side.bbox, side.t, frames, out.name, side.sim))
    return out


@dataclass
class Inputs:
    """One dataset's comparison inputs: the dataset, the per-frame estimates (CSV with its sidecar), the motion
    model both trackers use on it, and where runs are kept."""

    dataset: Path
    detections: Path
    model: str
    work: Path

    @property
    def name(self) -> str:
        return Path(self.dataset).name

    def detections_for(self, camera: str) -> Path:
        if camera == "measured":
            return Path(self.detections)
        return true_camera_detections(Path(self.dataset), Path(self.detections), self.work / "truecam")


class Runner:
    """Runs of both trackers on one dataset's inputs, kept in ``inputs.work`` under a key of everything they
    depend on (a rerun on the same estimates reuses them; new estimates make new runs)."""

    def __init__(self, inputs: Inputs, mods: AuthorsModules, workers: int = 1, log: Callable[[str], None] = print):
        self.inputs, self.mods, self.workers, self.log = inputs, mods, workers, log
        from posebop.formats.sidecar import sidecar_path

        self.digest = file_digest(inputs.detections, sidecar_path(inputs.detections))
        self._radius: dict[int, float] | None = None

    @functools.cached_property
    def instances(self) -> dict[int, dict[int, int]] | None:
        """scene_id -> {obj_id: count} from the dataset's targets list (what ``tracker run --scene-instances``
        reads; read once), or None when the dataset has none."""
        from posebop.layout import DatasetLayout
        from tracker.offline import read_scene_instances

        layout = DatasetLayout(Path(self.inputs.dataset))
        return read_scene_instances(layout) if layout.targets_json.is_file() else None

    @property
    def radius(self) -> dict[int, float]:
        from research.protocol import object_radii

        if self._radius is None:
            self._radius = object_radii(Path(self.inputs.dataset))
        return self._radius

    def true_is_measured(self, scenes: Sequence[int]) -> bool:
        """Whether the sidecar's camera poses are the dataset's true ones on ``scenes`` (to 1e-9 m / rad)."""
        from posebop.formats.sidecar import read_sidecar, sidecar_path

        side = read_sidecar(sidecar_path(self.inputs.detections))
        for sid in scenes:
            fr, cams = side.frames.get(sid), true_camera_poses(Path(self.inputs.dataset), sid)
            if fr is None or any(np.abs(T - cams[int(i)]).max() > 1e-9 for i, T in zip(fr.im_id, fr.T_wc, strict=True)):
                return False
        return True

    def authors(self, scenes: Sequence[int], camera: str = "measured", changes: Mapping | None = None
                ) -> AuthorsOutputs:
        key = key_of("authors", self.digest, sorted(scenes), camera, self.inputs.model, dict(changes or {}),
                     INTEGRATION_VARIANCE, CAMERA_COVARIANCE)
        path = self.inputs.work / "runs" / f"authors_{key}.npz"
        if path.is_file():
            return AuthorsOutputs.load(path)
        self.log(f"  the authors' tracker, {self.inputs.model}, {camera} camera, {dict(changes or {})}, "
                 f"scenes {list(scenes)}")
        out = run_authors(self.mods, self.inputs.dataset, self.inputs.detections_for(camera), scenes,
                          self.inputs.model, camera, changes, self.log)
        path.parent.mkdir(parents=True, exist_ok=True)
        out.save(path)
        return out

    def project(self, preset: str, scenes: Sequence[int], camera: str = "measured", changes: Mapping | None = None
                ) -> tuple[ProjectOutputs, Path]:
        """The project tracker with the shipped ``preset`` (and ``changes``, {section: {key: value}}): the
        stored states and the results CSV ``tracker run`` writes at the preset's thresholds."""
        from research.protocol import apply_changes
        from tracker.config import load_preset
        from tracker.offline import run_dataset

        cfg = apply_changes(load_preset(preset), dict(changes or {}))
        key = key_of("project", self.digest, sorted(scenes), camera, cfg.to_dict())
        csv = self.inputs.work / "runs" / f"{preset.replace('-', '')}{camera}{key}_{self.inputs.name}-test.csv"
        h5 = csv.with_suffix(".h5")
        if not (csv.is_file() and h5.is_file()):
            self.log(f"  the project's tracker, {preset}, {camera} camera, {dict(changes or {})}, "
                     f"scenes {list(scenes)}")
            t0 = time.perf_counter()
            s = run_dataset(Path(self.inputs.dataset), self.inputs.detections_for(camera), cfg, csv,
                            scene_ids=list(scenes))
            self.log(f"    {s.frames} frames, {1e3 * (time.perf_counter() - t0) / max(s.frames, 1):.0f} ms/frame")
        return ProjectOutputs.from_h5(h5), csv

    def sweep(self, tag: str, make: Callable[[float, float], list[Estimate]], scenes: Sequence[int]
              ) -> list[OperatingPoint]:
        """``sweep_points`` of ``make``, kept under ``tag`` (which must name everything ``make`` depends on)."""
        import dataclasses
        import json

        path = self.inputs.work / "sweeps" / f"{key_of(tag, self.digest, sorted(scenes), GRID)}.json"
        if path.is_file():
            return [OperatingPoint(**p) for p in json.loads(path.read_text())]
        t0 = time.perf_counter()
        pts = sweep_points(Path(self.inputs.dataset), make, scenes, self.workers)
        self.log(f"    swept {tag}: {len(pts)} threshold pairs in {time.perf_counter() - t0:.0f} s")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps([dataclasses.asdict(p) for p in pts]))
        return pts

    def score(self, csvs: Sequence[Path], scenes: Sequence[int]) -> list[tuple[float, float]]:
        """Recall and precision of results CSVs on ``scenes``, kept under the files' contents."""
        import json

        path = self.inputs.work / "scores" / f"{key_of([file_digest(c) for c in csvs], sorted(scenes))}.json"
        if path.is_file():
            return [tuple(x) for x in json.loads(path.read_text())]
        got = recall_precision(Path(self.inputs.dataset), list(csvs), scenes, self.workers)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got))
        return got


def estimates_label(detections: Path, digest: str) -> str:
    """Which estimates a result is on: the file, its content hash, and the simulator's profile and seed."""
    from posebop.formats.sidecar import read_sidecar, sidecar_path

    side = sidecar_path(detections)
    sim = (read_sidecar(side).sim or {}) if side.is_file() else {}
    prof = sim.get("profile")
    name = prof.get("method") if isinstance(prof, dict) else prof
    made = f", simulated: profile {name}, seed {sim.get('seed')}" if prof is not None else ""
    return f"{Path(detections).name} (CSV + sidecar sha256 {digest}{made})"


def _own_rule(preset: str) -> dict:
    """The output-rule options of ``preset`` that a threshold sweep keeps, as a candidate row's ``output``
    (:func:`candidate_sweep`): its confirmation count and line-of-sight rule, where set."""
    from tracker.config import load_preset

    o = load_preset(preset).output
    return ({"min_meas": o.min_meas} if o.min_meas else {}) | (
        {"line_of_sight": o.suppress_line_of_sight} if o.suppress_line_of_sight else {})


def compare(runner: Runner, scenes: Sequence[int], candidates: Sequence[Mapping] = ()) -> dict:
    """Both trackers on ``scenes`` of one dataset, each with both camera inputs: full output-threshold sweeps
    (fronts), their published points and the project's shipped presets, scored from the CSVs ``tracker eval``
    reads, and the per-frame estimates; each of ``candidates`` (ablation rows chosen on the tuning scenes) adds
    a front of its own."""
    from posebop.results import write_results

    inp = runner.inputs
    (per_frame,) = runner.score([Path(inp.detections)], scenes)
    sweeps: dict[str, list[OperatingPoint]] = {}
    points: dict[str, tuple[float, float]] = {}
    csvs: dict[str, str] = {}
    base = AUTHORS_PARAMS[inp.model]
    for camera in CAMERAS:
        cam = "" if camera == "measured" else ", true camera"
        out = runner.authors(scenes, camera)
        sweeps[f"authors{cam}"] = runner.sweep(f"authors {camera}", out.estimates, scenes)
        for kind, tau_r in AUTHORS_POINTS[inp.model].items():
            csv = inp.work / "presets" / f"authors{kind}{camera}_{inp.name}-test.csv"
            csv.parent.mkdir(parents=True, exist_ok=True)
            write_results(csv, out.estimates(base["t_validity_treshold"], tau_r))
            csvs[f"authors {kind}{cam}"] = str(csv)
        pooled: list[OperatingPoint] = []
        # where the sidecar already carries the true camera poses, the project's runs are the measured ones
        own = "measured" if camera == "true" and runner.true_is_measured(scenes) else camera
        for preset in PROJECT_PRESETS[inp.model]:
            # each preset's front: its own confirmation count and duplicate rule
            pooled += candidate_sweep(runner, {"tracker": "project", "preset": preset, "output": _own_rule(preset)},
                                      scenes, own)
            csvs[f"project {preset}{cam}"] = str(runner.project(preset, scenes, own)[1])
        sweeps[f"project{cam}"] = pooled
        every = list(pooled)
        for row in candidates:  # each candidate with both camera inputs, as the presets
            sweeps[f"{row['tracker']}, {row['label']}{cam}"] = got = candidate_sweep(
                runner, row, scenes, own if row["tracker"] == "project" else camera)
            every += got if row["tracker"] == "project" else []
        if candidates:  # the project's front over its shipped presets and the candidates together
            sweeps[f"{ALL}{cam}"] = every
    inst = runner.instances
    per_frame_inst = None
    if inst is not None:  # the same knowledge for all three: the scene's instances (a BOP targets list)
        per_frame_inst = told_scene_instances(runner, scenes, candidates, sweeps, csvs)
    for label, (r, p) in zip(csvs, runner.score([Path(c) for c in csvs.values()], scenes), strict=True):
        points[label] = (r, p)
    recalls = gap_levels(per_frame[0])
    return {"dataset": inp.name, "model": inp.model, "scenes": list(scenes), "detections": str(inp.detections),
            "candidates": [dict(c) for c in candidates],
            "estimates": estimates_label(inp.detections, runner.digest),
            "per_frame": {"recall": per_frame[0], "precision": per_frame[1]},
            **({"per_frame_instances": {"recall": per_frame_inst[0], "precision": per_frame_inst[1]}}
               if per_frame_inst is not None else {}),
            "fronts": {k: front_summary(v, per_frame_inst if INSTANCES in k and per_frame_inst else per_frame)
                       for k, v in sweeps.items()},
            "points": {k: {"recall": r, "precision": p, "csv": csvs[k]} for k, (r, p) in points.items()},
            "gap": {cam.lstrip(", ") or "measured camera": [
                {"recall": float(r), "project": a, "authors": b}
                for r, a, b in front_gap(sweeps.get(f"{ALL}{cam}", sweeps[f"project{cam}"]), sweeps[f"authors{cam}"],
                                         recalls)]
                for cam in ("", ", true camera")},
            **({"gap_instances": [{"recall": float(r), "project": a, "authors": b} for r, a, b in front_gap(
                sweeps[f"project, {INSTANCES}"], sweeps[f"authors, {INSTANCES}"], gap_levels(per_frame_inst[0]))]}
               if per_frame_inst is not None else {})}


INSTANCES = "told the scene's instances"


def gap_levels(per_frame_recall: float) -> np.ndarray:
    """The recalls the front gap tables read: from the per-frame recall - 0.10 up in steps of 0.02, below 1.1."""
    return np.round(per_frame_recall - 0.10 + 0.02 * np.arange(int(round((1.1 - per_frame_recall) / 0.02))), 3)


def told_scene_instances(runner: Runner, scenes: Sequence[int], candidates: Sequence[Mapping],
                         sweeps: dict, csvs: dict) -> tuple[float, float]:
    """Both trackers and the per-frame estimates told how many instances of each object the scene holds (the
    dataset's targets list: ``tracker run --scene-instances``), measured camera: the fronts (the project's over
    its presets and ``candidates``) into ``sweeps``, the points' CSVs into ``csvs``; returns the per-frame
    estimates' (recall, precision) with the same knowledge."""
    from posebop.results import read_results, write_results
    from research.fronts import limit_results

    inp, inst = runner.inputs, runner.instances
    folder = inp.work / "presets"
    folder.mkdir(parents=True, exist_ok=True)
    csv = folder / f"perframeinstances_{inp.name}-test.csv"
    wanted = set(scenes)
    write_results(csv, limit_results([e for e in read_results(Path(inp.detections))[0] if e.scene_id in wanted], inst))
    (per_frame,) = runner.score([csv], scenes)
    told = {"instances": True}
    sweeps[f"authors, {INSTANCES}"] = candidate_sweep(
        runner, {"tracker": "authors", "label": INSTANCES, "output": told}, scenes, "measured")
    out = runner.authors(scenes, "measured")
    base = AUTHORS_PARAMS[inp.model]
    for kind, tau_r in AUTHORS_POINTS[inp.model].items():
        c = folder / f"authors{kind}instances_{inp.name}-test.csv"
        write_results(c, out.estimates(base["t_validity_treshold"], tau_r, instances=inst))
        csvs[f"authors {kind}, {INSTANCES}"] = str(c)
    pooled: list[OperatingPoint] = []
    for preset in PROJECT_PRESETS[inp.model]:
        pooled += candidate_sweep(runner, {"tracker": "project", "label": preset, "preset": preset,
                                           "output": told | _own_rule(preset)}, scenes, "measured")
        _, run_csv = runner.project(preset, scenes, "measured")
        c = folder / f"{preset.replace('-', '')}instances_{inp.name}-test.csv"
        write_results(c, limit_results(read_results(run_csv)[0], inst))  # the tracker's own rule: its score order
        csvs[f"project {preset}, {INSTANCES}"] = str(c)
    for row in candidates:
        o = dict(row.get("output", {})) | told
        pooled += candidate_sweep(runner, {**row, "output": o}, scenes, "measured")
    sweeps[f"project, {INSTANCES}"] = pooled
    return per_frame


def ablation_rows(model: str) -> list[dict]:
    """The ablation's candidates (:func:`research.oracle_ablation.ablation_rows`) with the shipped presets."""
    return oracle_ablation.ablation_rows(model, PROJECT_PRESETS)


def candidate_sweep(runner: Runner, row: Mapping, scenes: Sequence[int], camera: str | None = None
                    ) -> list[OperatingPoint]:
    """The full sweep of one candidate (a row of :func:`ablation_rows`) on ``scenes``; ``camera`` overrides
    the row's camera input."""
    camera = camera or row.get("camera", "measured")
    # what the sweep depends on, not the label: rows that share a run and a rule share one sweep
    tag = f"ablation {({k: v for k, v in row.items() if k != 'label'}, camera)}"
    o = dict(row.get("output", {}))
    counts = o.get("min_meas", 0)
    if isinstance(counts, (list, tuple)):  # a pooled row: one sweep per confirmation count, one front
        return [p for _, sub in per_count_rows(row) for p in candidate_sweep(runner, sub, scenes, camera)]
    inst = runner.instances if o.get("instances") else None
    if row["tracker"] == "authors":
        run = runner.authors(scenes, camera, row.get("run"))

        def make(tt: float, tr: float) -> list[Estimate]:
            return run.estimates(tt, tr, o.get("reject_overlaps"), counts, inst)
    else:
        prun, csv = runner.project(row["preset"], scenes, camera, row.get("run"))
        tag = f"{tag} {csv.name}"  # the run's name holds its config's key: a re-tuned preset is a new sweep
        support = tuple(o["support"]) if o.get("support") else None

        def make(tt: float, tr: float) -> list[Estimate]:
            return prun.estimates(tt, tr, runner.radius, counts, o.get("suppress", True), support=support,
                                  instances=inst, sight_scale=float(o.get("line_of_sight", 0.0)))
    return runner.sweep(tag, make, scenes)


def per_count_rows(row: Mapping) -> list[tuple[int, dict]]:
    """(confirmation count, the row of that count alone) for each count of a pooled row (or its one count): the
    rows whose sweeps a pooled front is made of (shared with the rows of those counts)."""
    o = dict(row.get("output", {}))
    counts = o.get("min_meas", 0)
    out = []
    for n in counts if isinstance(counts, (list, tuple)) else [counts]:
        rest = {k: v for k, v in o.items() if k != "min_meas"} | ({"min_meas": n} if n else {})
        out.append((int(n), {k: v for k, v in row.items() if k != "output"} | ({"output": rest} if rest else {})))
    return out


def rule_points(runner: Runner, row: Mapping, tune: Sequence[int], held: Sequence[int]) -> dict:
    """The paper's operating-point rule (:func:`research.operating_point.choose`) on ``row``'s tuning front (its
    counts pooled), and each chosen point's figures on the held-out scenes (the same thresholds and count)."""
    from research.operating_point import choose, meets_rule

    (per_frame,) = runner.score([Path(runner.inputs.detections)], tune)
    tuning, held_out = [], {}
    for n, sub in per_count_rows(row):
        tuning += [replace(p, min_meas=n) for p in candidate_sweep(runner, sub, tune)]
        held_out.update({(p.tau_t, p.tau_r, n): p for p in candidate_sweep(runner, sub, held)})
    out = {"tuning_scenes": list(tune), "per_frame_tuning": {"recall": per_frame[0], "precision": per_frame[1]}}
    for kind, p in choose(tuning, per_frame).items():
        h = held_out[(p.tau_t, p.tau_r, p.min_meas)]
        out[kind] = {"tau_t": p.tau_t, "tau_r": p.tau_r, "min_meas": p.min_meas,
                     "meets_rule": meets_rule(kind, p, per_frame),
                     "tuning": {"recall": p.recall, "precision": p.precision},
                     "held_out": {"recall": h.recall, "precision": h.precision}}
    return out


def ablation(runner: Runner, scenes: Sequence[int], rows: Sequence[dict] | None = None) -> dict:
    """Each candidate of :func:`ablation_rows` on ``scenes`` (the tuning scenes): its full sweep, and what the
    paper's rule reads off its front against the per-frame estimates there."""
    inp = runner.inputs
    (per_frame,) = runner.score([Path(inp.detections)], scenes)
    out = []
    for row in rows if rows is not None else ablation_rows(inp.model):
        s = front_summary(candidate_sweep(runner, row, scenes), per_frame)
        out.append({**row, "precision_at_per_frame_recall": s["precision_at_per_frame_recall"],
                    "recall_at_per_frame_precision": s["recall_at_per_frame_precision"], "front": s["front"]})
        runner.log(f"    {row['tracker']}: {row['label']}: precision at per-frame recall "
                   f"{number_text(s['precision_at_per_frame_recall'])}, recall at per-frame precision "
                   f"{number_text(s['recall_at_per_frame_precision'])}")
    return {"dataset": inp.name, "model": inp.model, "scenes": list(scenes),
            "per_frame": {"recall": per_frame[0], "precision": per_frame[1]}, "rows": out}


def number_text(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def snapshot_inputs(inp: Inputs) -> Inputs:
    """``inp`` with its estimates (CSV and sidecar) copied into its work folder under their content hash, so
    that estimates rewritten while this runs cannot mix into it."""
    import shutil

    from posebop.formats.sidecar import sidecar_path

    digest = file_digest(inp.detections, sidecar_path(inp.detections))
    folder = inp.work / "estimates" / digest
    folder.mkdir(parents=True, exist_ok=True)
    csv = folder / Path(inp.detections).name
    for src, dst in ((Path(inp.detections), csv), (sidecar_path(inp.detections), sidecar_path(csv))):
        if src.is_file() and not dst.is_file():
            shutil.copyfile(src, dst)
    if file_digest(csv, sidecar_path(csv)) != digest:  # rewritten while being copied
        raise UserError(f"{inp.detections}: changed while being read; run again once it is written")
    return Inputs(inp.dataset, csv, inp.model, inp.work)
