"""The paper authors' tracker (github.com/priban42/temporal_pose, folder ``sam/``) as an external oracle, run on
exactly the inputs the project's tracker gets: the same BOP results CSV, the sidecar's pixel counts and
timestamps, and either the sidecar's measured camera poses or the dataset's true ones (``scene_camera.json``,
what the authors' own driver uses).

Nothing of theirs is copied here: their modules are imported at run time from a checkout the user names
(``--authors-src DIR``). The driver does what their ablation script does per frame (camera prior with
covariance 1e-6 I, their ``cov.measurement_covariance`` per detection, ``SamWrapper.insert_detections``, the
state extrapolated to the frame's time) with the parameter sets their script gives, and stores per output the
quantities their output rule reads (sqrt(det) of the 3x3 covariance blocks, det of the 6x6, position), so that
any output thresholds can be re-applied afterwards (:meth:`AuthorsOutputs.estimates`, the same rule as theirs:
thresholds, then same-label overlap rejection in their track order) without re-running their tracker.

Known facts applied at run time, never by editing their files: with gtsam 4.3 their constant-velocity
integration variance (``cov2_t`` / ``cov2_R`` 1e-12) makes iSAM2 throw at the second frame, 1e-8 runs; their
``State.py`` imports matplotlib (the Agg backend is selected first). Their label table is the HOPE names in
alphabetical order; labels only separate tracks, so the driver uses the obj_id itself.
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.results import Estimate
from posecore.errors import UserError
from posecore.geometry import invert
from research import oracle_ablation
from research.fronts import GRID, ProjectOutputs, front_gap, front_summary, sweep_points
from research.operating_point import OperatingPoint
from research.oracle_ablation import best_candidate  # noqa: F401 (the harness's rule, used by _run)
from research.sweep import recall_precision

# What their ablation script sets (its ``base_params`` for static and its commented-out dynamic set), as fields
# of their ``GlobalParams``: SynthHOPEStatic = constant pose, SynthHOPEDynamic = constant velocity.
AUTHORS_PARAMS: dict[str, dict[str, float]] = {
    "const-pose": {"cov_drift_lin_vel": 1e-8, "cov_drift_ang_vel": 1e-7, "outlier_rejection_treshold_trans": 0.10,
                   "outlier_rejection_treshold_rot": 10 * math.pi / 180, "t_validity_treshold": 2.5e-5,
                   "R_validity_treshold": 7.5e-4, "max_derivative_order": 0, "reject_overlaps": 0.05},
    "const-velocity": {"cov_drift_lin_vel": 0.1, "cov_drift_ang_vel": 1.0, "outlier_rejection_treshold_trans": 0.10,
                       "outlier_rejection_treshold_rot": 10 * math.pi / 180, "t_validity_treshold": 5e-6,
                       "R_validity_treshold": 7.5e-4, "max_derivative_order": 1, "reject_overlaps": 0.05},
}
# Their two published output points per model: the rotation threshold their script loops over (translation
# threshold unchanged): precision-oriented, recall-oriented.
AUTHORS_POINTS: dict[str, dict[str, float]] = {
    "const-pose": {"precision": 1.25e-5, "recall": 1.2e-4},
    "const-velocity": {"precision": 9.37e-4, "recall": 1.87e-3},
}
# gtsam 4.3 cannot factor their 1e-12 integration variance (IndeterminantLinearSystem at the second frame)
INTEGRATION_VARIANCE = 1e-8
CAMERA_COVARIANCE = 1e-6  # their driver's camera prior, times I(6)
CAMERAS = ("measured", "true")
ALL = "project, presets and candidate"  # the front of the project's shipped presets and candidate together
MODEL_OF = {"SynthHOPEStatic": "const-pose", "SynthHOPEDynamic": "const-velocity"}


@dataclass
class AuthorsModules:
    """Their modules, imported from a checkout: ``SamWrapper``, ``GlobalParams``, ``cov``."""

    SamWrapper: type
    GlobalParams: type
    cov: object
    src: Path


def load_authors(src: Path | str | None) -> AuthorsModules:
    """Import their ``sam/`` modules from ``src`` (the repository root or its ``sam/`` folder). UserError naming
    ``--authors-src`` when it is not given, not found or not importable."""
    if src is None:
        raise UserError("--authors-src DIR is required: a checkout of the authors' code (its sam/ folder)")
    src = Path(src)
    sam = src / "sam" if (src / "sam" / "SamWrapper.py").is_file() else src
    if not (sam / "SamWrapper.py").is_file():
        raise UserError(f"--authors-src {src}: no sam/SamWrapper.py there (a checkout of the authors' code)")
    import matplotlib

    matplotlib.use("Agg")  # their State.py imports pyplot; never open a window
    if str(sam) not in sys.path:
        sys.path.insert(0, str(sam))
    try:
        sw = importlib.import_module("SamWrapper")
        gp = importlib.import_module("GlobalParams")
        cov = importlib.import_module("cov")
    except ImportError as exc:
        raise UserError(f"--authors-src {src}: cannot import their tracker ({exc})") from None
    return AuthorsModules(sw.SamWrapper, gp.GlobalParams, cov, sam)


def authors_params(mods: AuthorsModules, model: str, changes: Mapping[str, float] | None = None):
    """Their ``GlobalParams`` for ``model`` (``const-pose`` / ``const-velocity``) as their script sets them, with
    ``changes`` (field -> value) over it and the integration variance gtsam 4.3 can factor."""
    if model not in AUTHORS_PARAMS:
        raise UserError(f"model '{model}': the authors' presets are {', '.join(AUTHORS_PARAMS)}")
    values = {**AUTHORS_PARAMS[model], **(changes or {})}
    params = mods.GlobalParams(**values)
    params.cov2_t = INTEGRATION_VARIANCE
    params.cov2_R = INTEGRATION_VARIANCE
    return params


# --------------------------------------------------------------------------------------------- outputs
@dataclass
class AuthorsOutputs:
    """Every output of their tracker per frame, in their order (label, then their track order), enough to
    re-apply any thresholds: ``frames[(scene_id, im_id)]`` = (T_co (n,4,4), obj_ids (n,), track ids (n,),
    positions in the world (n,3), vol_t (n,), vol_r (n,), det of the 6x6 covariance (n,), valid at the run's
    thresholds (n,), measurements of the track so far (n,))."""

    frames: dict[tuple[int, int], tuple] = field(default_factory=dict)
    reject_overlaps: float = 0.0

    def save(self, path: Path) -> None:
        keys = sorted(self.frames)
        counts = np.array([len(self.frames[k][1]) for k in keys], dtype=np.int64)

        def cat(i: int, shape: tuple) -> np.ndarray:
            parts = [self.frames[k][i] for k in keys if len(self.frames[k][1])]
            return np.concatenate(parts) if parts else np.zeros((0, *shape))

        tmp = Path(path).with_name(Path(path).name + ".tmp.npz")
        np.savez_compressed(tmp, keys=np.array(keys, dtype=np.int64).reshape(-1, 2), counts=counts,
                            T_co=cat(0, (4, 4)), obj=cat(1, ()), track=cat(2, ()), pos=cat(3, (3,)),
                            vol_t=cat(4, ()), vol_r=cat(5, ()), det=cat(6, ()), valid=cat(7, ()),
                            n_meas=cat(8, ()), reject_overlaps=np.array(self.reject_overlaps))
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> AuthorsOutputs:
        names = ("T_co", "obj", "track", "pos", "vol_t", "vol_r", "det", "valid", "n_meas")
        with np.load(path) as d:  # each access of an npz member decompresses it: read each once
            arrays = {k: d[k] for k in (*names, "keys", "counts", "reject_overlaps")}
        frames = {}
        start = 0
        for (sid, im), n in zip(arrays["keys"].tolist(), arrays["counts"].tolist(), strict=True):
            frames[(int(sid), int(im))] = tuple(arrays[k][start:start + n] for k in names)
            start += n
        return cls(frames, float(arrays["reject_overlaps"]))

    def subset(self, scene_ids: Iterable[int]) -> AuthorsOutputs:
        keep = set(scene_ids)
        return AuthorsOutputs({k: v for k, v in self.frames.items() if k[0] in keep}, self.reject_overlaps)

    def estimates(self, tau_t: float, tau_r: float, reject_overlaps: float | None = None, min_meas: int = 0
                  ) -> list[Estimate]:
        """Their output at thresholds (tau_t m^3, tau_r rad^3), scored as their export writes it (score 1);
        ``reject_overlaps`` (m) replaces the run's radius; ``min_meas`` > 0 (not theirs: an ablation) lets only
        tracks with that many measurements be valid."""
        r = self.reject_overlaps if reject_overlaps is None else reject_overlaps
        out = []
        for (sid, im), (T_co, obj, _, pos, vt, vr, det, _, n) in self.frames.items():
            if min_meas > 0:
                vt = np.where(n < min_meas, np.inf, vt)
            valid = authors_valid(obj, pos, vt, vr, det, tau_t, tau_r, r)
            out += [Estimate(sid, im, int(obj[i]), 1.0, T_co[i], -1.0) for i in np.nonzero(valid)[0]]
        return out


def authors_valid(obj: np.ndarray, pos: np.ndarray, vol_t: np.ndarray, vol_r: np.ndarray, det: np.ndarray,
                  tau_t: float, tau_r: float, reject_overlaps: float) -> np.ndarray:
    """Their output rule on one frame's outputs (in their order): valid when both volumes are under the
    thresholds; then, per label in order, a valid output closer than ``reject_overlaps`` (m) to an earlier
    valid one of the same label keeps the validity only if its covariance determinant is not the larger, and
    otherwise invalidates the earlier one (every earlier valid one within the radius is compared)."""
    n = len(obj)
    valid = np.zeros(n, dtype=bool)
    for i in range(n):
        ok = bool(vol_t[i] < tau_t and vol_r[i] < tau_r)
        if ok and reject_overlaps > 0:
            for j in range(i):
                if obj[j] == obj[i] and valid[j] and np.linalg.norm(pos[i] - pos[j]) < reject_overlaps:
                    if det[i] > det[j]:
                        ok = False
                    else:
                        valid[j] = False
        valid[i] = ok
    return valid


def _volumes(Q: np.ndarray) -> tuple[float, float, float]:
    """Their validity volumes of a 6x6 covariance ([rot; trans]): sqrt(det) of each 3x3 block, and det of all."""
    return (float(np.linalg.det(Q[3:6, 3:6]) ** 0.5), float(np.linalg.det(Q[:3, :3]) ** 0.5),
            float(np.linalg.det(Q)))


# ------------------------------------------------------------------------------------------------ runs
def true_camera_poses(dataset: Path, scene_id: int, split: str = "test") -> dict[int, np.ndarray]:
    """im_id -> true T_wc from the scene's ``scene_camera.json`` (what the authors' driver reads)."""
    from posebop.layout import DatasetLayout
    from posebop.scene import read_scene_camera

    path = DatasetLayout(Path(dataset), split).scene_file(scene_id, "scene_camera.json")
    out = {}
    for im, cam in read_scene_camera(path).items():
        if cam.T_cw is None:
            raise UserError(f"{path}: image {im} has no cam_R_w2c / cam_t_w2c (true camera poses)")
        out[int(im)] = invert(cam.T_cw)
    return out


def run_scene(mods: AuthorsModules, frames: Sequence, params, cameras: Mapping[int, np.ndarray] | None = None,
              ) -> tuple[dict[tuple[int, int], tuple], float]:
    """Their tracker over one scene's frames (``tracker.measurements.Frame``: time, camera, detections); the
    camera pose of each frame from ``cameras`` (im_id -> T_wc) when given, else the frame's measured one.
    Returns the per-frame outputs (see :class:`AuthorsOutputs`) and the seconds spent in their code."""
    sam = mods.SamWrapper(params)
    Q_cam = np.eye(6) * CAMERA_COVARIANCE
    out: dict[tuple[int, int], tuple] = {}
    spent = 0.0
    for fr in frames:
        T_wc = cameras[fr.im_id] if cameras is not None else fr.T_wc
        dets: dict[int, list] = {}
        for d in fr.detections:
            dets.setdefault(int(d.obj_id), []).append(
                {"T_co": d.T_co, "Q": mods.cov.measurement_covariance(d.T_co, d.n_px)})
        t0 = time.perf_counter()
        sam.insert_detections({"T_wc": T_wc, "Q": Q_cam}, dets, fr.t)
        state = sam.get_state().get_extrapolated_state(fr.t, T_wc)
        spent += time.perf_counter() - t0
        n_det = {tr.idx: tr.num_detected for trs in sam.tracks.tracks.values() for tr in trs}
        rows = [(label, tr) for label, trs in state.items() for tr in trs]
        n = len(rows)
        vols = np.array([_volumes(tr["Q"]) for _, tr in rows]).reshape(n, 3)
        out[(fr.scene_id, fr.im_id)] = (
            np.array([tr["T_co"] for _, tr in rows]).reshape(n, 4, 4),
            np.array([label for label, _ in rows], dtype=np.int64),
            np.array([tr["id"] for _, tr in rows], dtype=np.int64),
            np.array([tr["T_wo"][:3, 3] for _, tr in rows]).reshape(n, 3),
            vols[:, 0], vols[:, 1], vols[:, 2],
            np.array([bool(tr["valid"]) for _, tr in rows], dtype=bool),
            np.array([n_det[tr["id"]] for _, tr in rows], dtype=np.int64))
    return out, spent


def run_authors(mods: AuthorsModules, dataset: Path, detections: Path, scene_ids: Sequence[int], model: str,
                camera: str = "measured", changes: Mapping[str, float] | None = None,
                log: Callable[[str], None] = print) -> AuthorsOutputs:
    """Their tracker on ``scene_ids`` of ``dataset`` with the estimates of ``detections`` (its sidecar's pixel
    counts and times), camera poses ``measured`` (the sidecar's) or ``true`` (``scene_camera.json``)."""
    from tracker.measurements import read_measurements

    if camera not in CAMERAS:
        raise UserError(f"camera '{camera}': one of {', '.join(CAMERAS)}")
    params = authors_params(mods, model, changes)
    frames_by_scene, _ = read_measurements(Path(dataset), Path(detections), scene_ids=list(scene_ids))
    frames: dict[tuple[int, int], tuple] = {}
    for sid, frs in frames_by_scene.items():
        cams = true_camera_poses(Path(dataset), sid) if camera == "true" else None
        got, spent = run_scene(mods, frs, params, cams)
        frames.update(got)
        log(f"    scene {sid}: {len(frs)} frames, {1e3 * spent / max(len(frs), 1):.0f} ms/frame in their tracker")
    return AuthorsOutputs(dict(sorted(frames.items())), float(params.reject_overlaps))


# ------------------------------------------------------------------------------------ the comparison
# The paper's points with real CosyPose (design notes, section 7; recall, precision)
PAPER_POINTS: dict[str, dict[str, tuple[float, float]]] = {
    "SynthHOPEStatic": {"paper per-frame": (0.53, 0.69), "paper recall-oriented": (0.74, 0.85),
                        "paper precision-oriented": (0.63, 0.89), "paper short-horizon": (0.54, 0.75)},
    "SynthHOPEDynamic": {"paper per-frame": (0.44, 0.66), "paper recall-oriented": (0.45, 0.76),
                         "paper precision-oriented": (0.41, 0.79), "paper short-horizon": (0.40, 0.71)},
}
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
            outs, csv = runner.project(preset, scenes, own)
            pooled += runner.sweep(f"project {preset} {own} {csv.name}",
                                   lambda tt, tr, o=outs: o.estimates(tt, tr, runner.radius), scenes)
            csvs[f"project {preset}{cam}"] = str(csv)
        sweeps[f"project{cam}"] = pooled
        every = list(pooled)
        if camera != "measured":  # the candidates are read with the camera input the project gets
            continue
        for row in candidates:
            sweeps[f"{row['tracker']}, {row['label']}"] = got = candidate_sweep(runner, row, scenes, camera)
            every += got if row["tracker"] == "project" else []
        if candidates:  # the project's front over its shipped presets and the candidates together
            sweeps[ALL] = every
    for label, (r, p) in zip(csvs, runner.score([Path(c) for c in csvs.values()], scenes), strict=True):
        points[label] = (r, p)
    recalls = np.round(per_frame[0] - 0.10 + 0.02 * np.arange(int(round((1.1 - per_frame[0]) / 0.02))), 3)
    return {"dataset": inp.name, "model": inp.model, "scenes": list(scenes), "detections": str(inp.detections),
            "candidates": [dict(c) for c in candidates],
            "estimates": estimates_label(inp.detections, runner.digest),
            "per_frame": {"recall": per_frame[0], "precision": per_frame[1]},
            "fronts": {k: front_summary(v, per_frame) for k, v in sweeps.items()},
            "points": {k: {"recall": r, "precision": p, "csv": csvs[k]} for k, (r, p) in points.items()},
            "gap": {cam.lstrip(", ") or "measured camera": [
                {"recall": float(r), "project": a, "authors": b}
                for r, a, b in front_gap(sweeps.get(f"{ALL}{cam}", sweeps[f"project{cam}"]), sweeps[f"authors{cam}"],
                                         recalls)]
                for cam in ("", ", true camera")}}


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
        pts = []
        for n in counts:  # each as the row of that count alone would be (shared sweeps)
            rest = {k: v for k, v in o.items() if k != "min_meas"} | ({"min_meas": n} if n else {})
            sub = {k: v for k, v in row.items() if k != "output"} | ({"output": rest} if rest else {})
            pts += candidate_sweep(runner, sub, scenes, camera)
        return pts
    if row["tracker"] == "authors":
        run = runner.authors(scenes, camera, row.get("run"))

        def make(tt: float, tr: float) -> list[Estimate]:
            return run.estimates(tt, tr, o.get("reject_overlaps"), counts)
    else:
        prun, _ = runner.project(row["preset"], scenes, camera, row.get("run"))
        support = tuple(o["support"]) if o.get("support") else None

        def make(tt: float, tr: float) -> list[Estimate]:
            return prun.estimates(tt, tr, runner.radius, counts, o.get("suppress", True), support=support)
    return runner.sweep(tag, make, scenes)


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
                   f"{_f(s['precision_at_per_frame_recall'])}, recall at per-frame precision "
                   f"{_f(s['recall_at_per_frame_precision'])}")
    return {"dataset": inp.name, "model": inp.model, "scenes": list(scenes),
            "per_frame": {"recall": per_frame[0], "precision": per_frame[1]}, "rows": out}


def _f(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


# ------------------------------------------------------------------------------------------- reporting
def figure_of(result: dict, path: Path) -> Path:
    """The recall-precision figure of one dataset's comparison."""
    from research.fronts import figure

    pf = result["per_frame"]
    curves = {f"{k} front": v["front"] for k, v in result["fronts"].items()}
    pts = {k: (v["recall"], v["precision"]) for k, v in result["points"].items() if "true camera" not in k}
    return figure(path, f"{result['dataset']}, held-out scenes {result['scenes']} ({result['model']})",
                  (pf["recall"], pf["precision"]), curves, pts, PAPER_POINTS.get(result["dataset"], {}))


def markdown(results: Sequence[dict], ablations: Sequence[dict], commands: Sequence[str]) -> str:
    """The report page: per dataset the fronts' figures and the points, the front gap, the ablation table."""
    lines = ["# The authors' tracker as an oracle, on the same estimates", "",
             "Both trackers on the same per-frame estimates, pixel counts and times (the sidecar of the CSV), "
             "each with the measured camera poses of the sidecar and with the true ones of `scene_camera.json` "
             "(what the authors' driver reads). The authors' tracker is their code (`sam/`), run from the "
             "checkout given with `--authors-src` with the parameters of their `sam/ablation.py` (integration "
             "variance 1e-8: gtsam 4.3 cannot factor their 1e-12). Fronts: 13 x 13 output thresholds (tau_t "
             "1e-10.5..1e-3.5 m^3, tau_r 1e-8..1e-1 rad^3), re-applied to stored runs with each tracker's own "
             "output rule; points: the BOP CSVs scored as `tracker eval` scores them (recall = BOP AR, "
             "precision with the same errors; visib_fract >= 0.05, every frame). A row 'output after 0/3/5/10 "
             "measurements, pooled' is one front over the sweeps of those confirmation counts (`output.min_meas`, "
             "an output-rule parameter like the thresholds). The project's candidate for the held-out scenes is "
             "the ablation row whose tuning front lies highest over the compared recall range (mean of its best "
             "precision at recall >= per-frame - 0.10, ..., + 0.14 in steps of 0.02); the front gap tables read "
             f"the front of the shipped presets and the candidate together ('{ALL}').", "",
             "Commands:", "", "```", *commands, "```", ""]
    chosen = {a["dataset"]: "chosen on the tuning scenes (ablation below)" for a in ablations}
    for r in results:
        pf = r["per_frame"]
        lines += [f"## {r['dataset']} ({r['model']}), held-out scenes {r['scenes']}", "",
                  f"![fronts](figures/authors_oracle_{r['dataset']}.png)", "",
                  f"Estimates: `{r.get('estimates', r['detections'])}`. Per-frame: recall {pf['recall']:.3f}, "
                  f"precision {pf['precision']:.3f}."
                  + (f" Candidate {chosen.get(r['dataset'], '(no ablation on this dataset; a fixed choice)')}: "
                     f"{'; '.join(c['label'] for c in r['candidates'])}." if r.get("candidates") else ""), "",
                  "| front | precision at per-frame recall | recall at per-frame precision |", "|---|---|---|"]
        for k, v in r["fronts"].items():
            lines.append(f"| {k} | {_f(v['precision_at_per_frame_recall'])} | "
                         f"{_f(v['recall_at_per_frame_precision'])} |")
        lines += ["", "| point | recall | precision |", "|---|---|---|"]
        lines += [f"| {k} | {v['recall']:.3f} | {v['precision']:.3f} |" for k, v in r["points"].items()]
        lines += ["", "Best precision at recall >= R on each front (project / authors):", "",
                  "| R | " + " | ".join(r["gap"]) + " |", "|---|" + "---|" * len(r["gap"])]
        levels = [g["recall"] for g in next(iter(r["gap"].values()))]
        for i, lvl in enumerate(levels):
            cells = [f"{_f(g[i]['project'])} / {_f(g[i]['authors'])}" for g in r["gap"].values()]
            if all(c == "- / -" for c in cells):
                break
            lines.append(f"| {lvl:.3f} | " + " | ".join(cells) + " |")
        lines.append("")
    for a in ablations:
        pf = a["per_frame"]
        lines += [f"## Ablation: {a['dataset']} ({a['model']}), tuning scenes {a['scenes']}", "",
                  f"Per-frame there: recall {pf['recall']:.3f}, precision {pf['precision']:.3f}. Each row is a "
                  "full sweep; `run` rows track again, `output` rows re-apply another output rule to the "
                  "reference run.", "",
                  "| tracker | candidate | precision at per-frame recall | recall at per-frame precision |",
                  "|---|---|---|---|"]
        lines += [f"| {row['tracker']} | {row['label']} | {_f(row['precision_at_per_frame_recall'])} | "
                  f"{_f(row['recall_at_per_frame_precision'])} |" for row in a["rows"]]
        lines.append("")
    return "\n".join(lines)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float):
        return float(f"{x:.6g}")
    return x


# ------------------------------------------------------------------------------------------------- CLI
def build_parser():
    from posecore.cli import ArgumentParser, add_common_options

    p = ArgumentParser(prog="python -m research.authors_oracle",
                       description="The authors' tracker (their sam/, from --authors-src) and the project's on "
                                   "the same estimates: full output-threshold sweeps on the held-out scenes, "
                                   "fronts (OUT/authors_oracle.json, OUT/figures/authors_oracle_*.png, "
                                   "OUT/authors_oracle.md) and the ablation on the tuning scenes. Run from the "
                                   "repository root.")
    p.add_argument("--authors-src", type=Path, default=None,
                   help="a checkout of github.com/priban42/temporal_pose (the folder holding sam/)")
    p.add_argument("--static", type=Path, help="SynthHOPEStatic-like dataset (constant pose)")
    p.add_argument("--dynamic", type=Path, help="SynthHOPEDynamic-like dataset (constant velocity)")
    p.add_argument("--measurements", type=Path, default=Path("data/measurements"),
                   help="folder of the per-frame estimates: cosypose_{DATASET}-test.csv and its sidecar "
                        "(default data/measurements)")
    p.add_argument("--out", type=Path, default=Path("results"), help="JSON, figures and page (default results)")
    p.add_argument("--work", type=Path, default=Path("data/authors_oracle"),
                   help="runs, sweeps and point CSVs (default data/authors_oracle)")
    p.add_argument("--tune-scenes", type=int, default=3, metavar="N",
                   help="the first N scenes tune (the ablation runs there), the others are held out (default 3)")
    p.add_argument("--ablation", choices=("all", "static", "dynamic", "none"), default="all",
                   help="the datasets whose tuning scenes the ablation runs on (default all)")
    p.add_argument("--workers", type=int, default=1, help="evaluation processes (default 1)")
    add_common_options(p)
    return p


def _run(args) -> int:
    from posecore.cli import check_options, check_output_path
    from research.protocol import split_scenes

    check_options(args, {"workers": (1, None, False), "tune_scenes": (1, None, False)})
    if args.static is None and args.dynamic is None:
        raise UserError("give --static DATASET and/or --dynamic DATASET")
    inputs = []
    ablate = []
    for opt, ds, model in (("--static", args.static, "const-pose"), ("--dynamic", args.dynamic, "const-velocity")):
        if ds is None:
            continue
        ablate.append(args.ablation in ("all", opt[2:]))
        if not Path(ds).is_dir():
            raise UserError(f"{opt} {ds}: no such dataset folder")
        det = Path(args.measurements) / f"cosypose_{Path(ds).name}-test.csv"
        if not det.is_file():
            raise UserError(f"--measurements {args.measurements}: no {det.name} (make measurements writes it)")
        inputs.append(Inputs(Path(ds), det, model, Path(args.work) / Path(ds).name))
    mods = load_authors(args.authors_src)  # refuse before any work
    check_output_path(args.out, "--out", folder=True)
    out = Path(args.out)
    command = " ".join(["python -m research.authors_oracle", *sys.argv[1:]])
    # the dynamic dataset first (the open question is there); the held-out comparisons before the ablation, the
    # page rewritten after each step (all runs, sweeps and scores are kept: a rerun continues where one stopped)
    order = sorted(zip(inputs, ablate, strict=True), key=lambda x: x[0].model != "const-velocity")
    runners = [(Runner(snapshot_inputs(inp), mods, args.workers), with_ablation) for inp, with_ablation in order]
    results: list[dict] = []
    ablations: list[dict] = []
    for runner, _ in runners:  # the held-out comparisons first, then the ablations (the page rewritten after each)
        tune, held = split_scenes(runner.inputs.dataset, args.tune_scenes)
        print(f"{runner.inputs.name}: held-out scenes {held}")
        results.append(compare(runner, held))
        write_outputs(out, results, ablations, command)
    for i, (runner, with_ablation) in enumerate(runners):
        tune, held = split_scenes(runner.inputs.dataset, args.tune_scenes)
        if with_ablation:
            print(f"{runner.inputs.name}: ablation on tuning scenes {tune}")
            ablations.append(ablation(runner, tune))
            best = best_candidate(ablations[-1])  # the best project candidate there also gets a held-out front
        else:  # no ablation here: the recall preset with confirmation counts pooled, a choice made elsewhere
            best = oracle_ablation.pooled_row(runner.inputs.model, PROJECT_PRESETS)
        if best is not None:
            print(f"{runner.inputs.name}: held-out scenes {held}, with the candidate {best['label']}")
            results[i] = compare(runner, held, [best])
        write_outputs(out, results, ablations, command)
    print(f"wrote {out / 'authors_oracle.md'}")
    return 0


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


def write_outputs(out: Path, results: Sequence[dict], ablations: Sequence[dict], command: str) -> None:
    """The JSON, the figures and the page of what has been compared so far."""
    import json

    (out / "figures").mkdir(parents=True, exist_ok=True)
    for r in results:
        figure_of(r, out / "figures" / f"authors_oracle_{r['dataset']}.png")
    (out / "authors_oracle.json").write_text(json.dumps(_jsonable({"command": command, "comparison": results,
                                                                   "ablation": ablations}), indent=1) + "\n")
    (out / "authors_oracle.md").write_text(markdown(results, ablations, [command]) + "\n")


def main(argv: list[str] | None = None) -> int:
    from posecore.cli import run_cli

    return run_cli("research.authors_oracle", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
