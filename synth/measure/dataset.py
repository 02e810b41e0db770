"""``measure_dataset``: simulated per-frame estimates for every scene of a BOP dataset with ground truth, written
as a BOP results CSV plus a JSON sidecar keyed to its rows (format: docs/formats.md)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.formats.scene_extra import read_scene_extra
from posebop.formats.sidecar import Sidecar, SidecarFrames, sidecar_path, write_sidecar
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.models import read_models_info
from posebop.results import Estimate, results_name, write_results
from posebop.scene import read_camera_json, read_scene_camera, read_scene_gt, read_scene_gt_info
from posecore.engine import Engine, LocalEngine
from posecore.errors import ConfigError
from posecore.geometry import invert
from synth.measure.profile import Profile
from synth.measure.simulator import ERROR_NAMES, FrameInput, SceneSimulator, SimDetection

__all__ = ["MeasureReport", "SceneData", "load_scene", "measure_dataset", "sidecar_path"]


@dataclass
class SceneData:
    """Per-frame inputs of one scene: simulator frames, timestamps (s) and measured camera poses ``T_wc`` (m)."""

    scene_id: int
    frames: list[FrameInput]
    t: np.ndarray
    T_wc: np.ndarray


def load_scene(layout: DatasetLayout, scene_id: int, width: int, height: int, fps: float = DEFAULT_FPS) -> SceneData:
    """Read GT, visibility, cameras and ``scene_extra.h5`` (measured camera, timestamps, blur) of a scene.

    Without ``scene_extra.h5`` the camera pose is the true one of ``scene_camera.json``, ``t = im_id / fps`` and
    no frame is blurred. ConfigError when GT files are missing."""
    for name in ("scene_gt.json", "scene_gt_info.json", "scene_camera.json"):
        if not layout.scene_file(scene_id, name).is_file():
            raise ConfigError(f"{layout.scene_file(scene_id, name)}: missing; 'synth measure' needs ground truth "
                              "(scene_gt.json and scene_gt_info.json): it simulates an estimator from the GT, "
                              "so a dataset without GT (real data) cannot be measured")
    gt = read_scene_gt(layout.scene_file(scene_id, "scene_gt.json"))
    info = read_scene_gt_info(layout.scene_file(scene_id, "scene_gt_info.json"))
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    im_ids = sorted(gt)
    n = len(im_ids)
    T_wc = np.array([np.eye(4) if cams[k].T_cw is None else invert(cams[k].T_cw) for k in im_ids])
    t = np.array(im_ids, dtype=np.float64) / fps
    blurred = np.zeros(n, dtype=bool)
    exposure = np.zeros(n)
    h5p = layout.scene_h5(scene_id)
    if h5p.is_file():
        extra = read_scene_extra(h5p)
        if extra.T_wc_measured is not None and len(extra.T_wc_measured) >= n:
            T_wc = extra.T_wc_measured[:n]
        if len(extra.timestamps) >= n:
            t = extra.timestamps[:n]
        if extra.blurred is not None:
            blurred = extra.blurred[:n]
        if extra.exposure_s is not None:
            exposure = extra.exposure_s[:n]
    frames = []
    prev_uv = None
    for k, im_id in enumerate(im_ids):
        insts, infs = gt[im_id], info[im_id]
        T_co = np.array([g.T_co for g in insts]).reshape(-1, 4, 4)
        K = cams[im_id].K
        ctr = T_co[:, :3, 3]
        uv = (ctr @ K.T)[:, :2] / np.maximum(ctr[:, 2:3], 1e-6)
        speed = np.zeros(len(insts))
        if blurred[k] and prev_uv is not None and len(prev_uv) == len(uv) and k > 0:
            dt = max(float(t[k] - t[k - 1]), 1e-6)
            speed = np.linalg.norm(uv - prev_uv, axis=1) / dt * exposure[k]
        prev_uv = uv
        px_all = np.array([max(i.px_count_all, 1) for i in infs], dtype=np.float64)
        frames.append(FrameInput(
            im_id=im_id, T_co=T_co, obj_ids=np.array([g.obj_id for g in insts], dtype=np.int64),
            visib=np.array([i.visib_fract for i in infs], dtype=np.float64),
            px=np.array([i.px_count_visib for i in infs], dtype=np.float64),
            trunc=1.0 - np.array([i.px_count_valid for i in infs], dtype=np.float64) / px_all,
            bbox=np.array([i.bbox_visib for i in infs], dtype=np.int64).reshape(-1, 4),
            speed_px=speed, blurred=bool(blurred[k]), K=K, width=width, height=height))
    return SceneData(scene_id, frames, t, T_wc)


def dataset_pixel_scale(layout: DatasetLayout, scene_ids: Sequence[int], visib_min: float = 0.05) -> float | None:
    """The dataset's pixel scale for the estimator profile's size model (``SizeModel``): the median visible pixel
    count of the GT instances with ``visib_fract >= visib_min`` over ``scene_ids``; None when there are none."""
    px = [i.px_count_visib for sid in scene_ids
          for rows in read_scene_gt_info(layout.scene_file(sid, "scene_gt_info.json")).values()
          for i in rows if i.visib_fract >= visib_min and i.px_count_visib > 0]
    return float(np.median(px)) if px else None


@dataclass
class MeasureReport:
    """What ``measure_dataset`` wrote: files, row count and the count of each error kind."""

    csv: Path
    sidecar: Path
    rows: int = 0
    scenes: int = 0
    frames: int = 0
    kinds: dict = field(default_factory=dict)

    def __str__(self) -> str:
        kinds = ", ".join(f"{k} {v}" for k, v in self.kinds.items())
        return (f"{self.rows} estimates over {self.scenes} scenes / {self.frames} frames -> {self.csv} "
                f"(+ {self.sidecar.name}); {kinds}")


@dataclass
class _SceneMeasurements:
    scene_id: int
    rows: list[Estimate]
    cols: dict[str, list]
    frames: SidecarFrames


def _measure_scene_job(job: tuple) -> _SceneMeasurements:
    """One scene's estimates (a process-pool job: everything it needs comes in ``job``)."""
    layout, sid, width, height, profile, infos, seed, pixel_scale = job
    sc = load_scene(layout, sid, width, height)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sid,)))
    sim = SceneSimulator(profile, infos, rng, pixel_scale=pixel_scale)
    rows: list[Estimate] = []
    cols: dict[str, list] = {"n_px": [], "bbox": [], "t": [], "gt_id": [], "error": []}
    for k, fr in enumerate(sc.frames):
        dets: list[SimDetection] = sim.frame(fr)
        time_s = round(profile.timing.base_s + profile.timing.per_detection_s * len(dets), 6)
        for d in dets:
            rows.append(Estimate(sid, fr.im_id, d.obj_id, d.score, d.T_co, time_s))
            cols["n_px"].append(float(d.n_px))
            cols["bbox"].append([int(v) for v in d.bbox])
            cols["t"].append(float(sc.t[k]))
            cols["gt_id"].append(int(d.gt_id))
            cols["error"].append(ERROR_NAMES[d.error])
    frames = SidecarFrames(np.array([f.im_id for f in sc.frames], dtype=np.int64), sc.t, sc.T_wc)
    return _SceneMeasurements(sid, rows, cols, frames)


def measure_dataset(dataset: Path, profile: Profile, out_dir: Path, seed: int = 0, split: str = "test",
                    scene_ids: Sequence[int] | None = None, dataset_name: str | None = None,
                    progress: bool = True, workers: int = 1, engine: Engine | None = None) -> MeasureReport:
    """Simulate ``profile``'s estimator on every (or the given) scene of ``dataset`` and write
    ``out_dir/{method}_{dataset}-{split}.csv`` (BOP results, t in mm, ``time`` = simulated seconds per image)
    and its sidecar ``*.sidecar.json``. Deterministic: the same seed gives the same bytes, whatever ``workers``
    (processes, one scene each) or ``engine`` (default: ``workers`` local processes; a Ray engine's workers read
    the dataset, so they must see it: :meth:`posecore.engine.Engine.check_shared`).

    ConfigError (the CLI's exit 2) for a folder that is not a BOP dataset with ground truth."""
    from tqdm import tqdm

    dataset = Path(dataset)
    layout = DatasetLayout(dataset, split)
    if not layout.camera_json.is_file() or not (layout.models_dir / "models_info.json").is_file():
        raise ConfigError(f"{dataset}: not a BOP dataset (needs camera.json and models/models_info.json)")
    all_ids = layout.scene_ids()
    if not all_ids:
        raise ConfigError(f"{layout.split_dir}: no scenes")
    ids = list(all_ids if scene_ids is None else scene_ids)
    missing = sorted(set(ids) - set(all_ids))
    if missing:
        raise ConfigError(f"{dataset}: no scene(s) {missing} in split '{split}' (has {all_ids})")
    for sid in ids:
        for name in ("scene_gt.json", "scene_gt_info.json"):
            if not layout.scene_file(sid, name).is_file():
                raise ConfigError(f"{dataset}: scene {sid} has no {name}: 'synth measure' simulates an estimator "
                                  "from ground truth and cannot measure a dataset without GT (use a real "
                                  "estimator's BOP results CSV with 'tracker run' instead)")
    cam = read_camera_json(layout.camera_json)
    infos = read_models_info(layout.models_dir / "models_info.json")
    name = dataset_name or dataset.resolve().name
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / results_name(profile.method, name, split)
    side_path = sidecar_path(csv_path)
    report = MeasureReport(csv_path, side_path, kinds={k: 0 for k in ERROR_NAMES})
    rows: list[Estimate] = []
    cols: dict[str, list] = {"n_px": [], "bbox": [], "t": [], "gt_id": [], "error": []}
    frames_out: dict[int, SidecarFrames] = {}
    # every scene of the dataset, so that a scene's estimates do not depend on which scenes are measured
    pixel_scale = dataset_pixel_scale(layout, [sid for sid in all_ids if layout.scene_file(
        sid, "scene_gt_info.json").is_file()]) if profile.size.enabled and profile.size.relative else None
    jobs = [(layout, sid, cam.width, cam.height, profile, infos, seed, pixel_scale) for sid in ids]
    engine = engine if engine is not None else LocalEngine(workers)
    engine.check_shared(dataset, read_only=True)
    # scenes draw from their own seeded generators, so how they are scheduled cannot change a byte
    with tqdm(total=len(jobs), desc="scenes", unit="sc", disable=not progress) as bar:
        parts = engine.map(_measure_scene_job, jobs, label=lambda job: f"scene {job[1]}",
                           on_done=lambda *_: bar.update(1))
    for part in parts:
        rows += part.rows
        for key, values in part.cols.items():
            cols[key] += values
        for e in part.cols["error"]:
            report.kinds[e] += 1
        frames_out[part.scene_id] = part.frames
        report.scenes += 1
        report.frames += len(part.frames.im_id)
    report.rows = write_results(csv_path, rows)
    sim = {"gt_id": cols["gt_id"], "error": cols["error"], "seed": seed, "dataset": name,
           "profile": profile.to_dict()}
    write_sidecar(side_path, Sidecar(n_px=np.array(cols["n_px"], dtype=np.float64),
                                     bbox=np.array(cols["bbox"], dtype=np.int64).reshape(-1, 4),
                                     t=np.array(cols["t"], dtype=np.float64), frames=frames_out,
                                     csv=csv_path.name, sim=sim))
    return report
