"""The paper authors' tracker (github.com/priban42/temporal_pose, folder ``sam/``) run from a checkout the
user names (``--authors-src DIR``), and its stored outputs.

Nothing of theirs is copied here: their modules are imported at run time. The driver does what their ablation
script does per frame (camera prior with covariance 1e-6 I, their ``cov.measurement_covariance`` per detection,
``SamWrapper.insert_detections``, the state extrapolated to the frame's time) with the parameter sets their
script gives, and stores per output the quantities their output rule reads (sqrt(det) of the 3x3 covariance
blocks, det of the 6x6, position), so that any output thresholds can be re-applied afterwards
(:meth:`AuthorsOutputs.estimates`, the same rule as theirs: thresholds, then same-label overlap rejection in
their track order) without re-running their tracker.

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

    def estimates(self, tau_t: float, tau_r: float, reject_overlaps: float | None = None, min_meas: int = 0,
                  instances: Mapping[int, Mapping[int, int]] | None = None) -> list[Estimate]:
        """Their output at thresholds (tau_t m^3, tau_r rad^3), scored as their export writes it (score 1);
        ``reject_overlaps`` (m) replaces the run's radius; ``min_meas`` > 0 (not theirs: an ablation) lets only
        tracks with that many measurements be valid; ``instances`` (scene_id -> {obj_id: count}, not theirs: the
        knowledge ``tracker run --scene-instances`` gives the project's tracker) keeps per label only as many
        valid outputs as the scene holds, the smaller covariance determinant first (their overlap rule's
        preference)."""
        from tracker.output import limit_instances

        r = self.reject_overlaps if reject_overlaps is None else reject_overlaps
        out = []
        for (sid, im), (T_co, obj, _, pos, vt, vr, det, _, n) in self.frames.items():
            if min_meas > 0:
                vt = np.where(n < min_meas, np.inf, vt)
            valid = authors_valid(obj, pos, vt, vr, det, tau_t, tau_r, r)
            if instances is not None:
                valid = limit_instances(obj, valid, -np.asarray(det, dtype=np.float64), instances.get(sid, {}))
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
