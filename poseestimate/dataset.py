"""``estimate_dataset``: run a per-frame estimator on the RGB images of a BOP dataset and write what ``synth
measure`` writes: a BOP results CSV (``time`` = measured seconds per image) and its sidecar (visible pixels and box
per row from the estimate's own silhouette, frame timestamps and measured camera poses), so that ``tracker run``,
``tracker eval``, ``synth measure-report`` and the viewers read it unchanged.

Needs no ground truth: only ``camera.json``, ``models/``, and per scene ``scene_camera.json`` (K per image) and
``rgb/`` (``--method rgbd``: also ``depth/`` and ``depth_scale``). Scenes run in parallel (one process each);
every finished scene is kept in a part file next to the output, so an interrupted run resumes where it stopped
and gives the same files.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats.scene_extra import read_scene_extra
from posebop.formats.sidecar import Sidecar, SidecarFrames, sidecar_path, write_sidecar
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.results import Estimate, results_name, write_results
from posebop.scene import read_camera_json, read_scene_camera
from posecore.engine import NO_PROGRESS, Engine, LocalEngine, Progress, thread_env
from posecore.errors import UserError
from posecore.geometry import invert
from poseestimate.rgb import RgbSettings
from poseestimate.rgbd import RgbdSettings
from poseestimate.templates import (
    TemplateSet,
    TemplateSettings,
    build_templates,
    default_cache_path,
    fingerprint,
    load_templates,
    read_template_meta,
    save_templates,
)

METHODS = ("sift", "rgbd")
PART_VERSION = 1


def resolve_templates(models_dir: Path, templates: Path | None = None, rebuild: bool = False,
                      settings: TemplateSettings | None = None,
                      progress: Callable[[int, int], None] | None = None, workers: int = 1,
                      engine: Engine | None = None) -> Path:
    """The template set for ``models_dir``: ``templates`` (or the user cache's file for these models' fingerprint
    with ``settings``), built with ``settings`` when missing (or with ``rebuild``; one model per task of
    ``engine``, default ``workers`` local processes). An existing file is checked
    against these models with the settings it was built with: one built for other models is refused
    (UserError) unless ``rebuild``. Returns its path."""
    settings = settings or TemplateSettings()
    path = Path(templates) if templates is not None else default_cache_path(fingerprint(models_dir, settings))
    if path.is_file() and not rebuild:
        try:
            built_with = TemplateSettings.from_dict(read_template_meta(path)["settings"])
            load_templates(path, fingerprint(models_dir, built_with))  # checks format and fingerprint
            return path
        except UserError as exc:
            if templates is not None:  # the user's file: never replaced unasked
                raise
            # the cache's own entry (a crash while it was copied, a full disk): rebuilt, as a missing one is
            print(f"estimate: {exc}: rebuilding this template cache entry", file=sys.stderr)
    if progress is None:
        # a run that needs its template set built first says so: it takes minutes, once per model set
        print(f"estimate: building the template set of {models_dir} into {path} (once per model set)",
              file=sys.stderr)
    save_templates(path, build_templates(models_dir, settings, progress, workers=workers, engine=engine))
    return path


@dataclass(frozen=True)
class _Job:
    layout: DatasetLayout
    scene_id: int
    templates: Path
    settings: RgbSettings | RgbdSettings
    part: Path
    method: str = "sift"


def _scene_frames(layout: DatasetLayout, sid: int) -> tuple[list[int], dict, SidecarFrames]:
    """Image ids, per-image cameras and the sidecar's frame record (measured camera and timestamps from
    ``scene_extra.h5`` when there is one, else ``scene_camera.json``'s camera and ``im_id / DEFAULT_FPS`` s)."""
    cams = read_scene_camera(layout.scene_file(sid, "scene_camera.json"))
    ids = sorted(cams)
    T_wc = np.array([np.eye(4) if cams[k].T_cw is None else invert(cams[k].T_cw) for k in ids]).reshape(-1, 4, 4)
    t = np.array(ids, dtype=np.float64) / DEFAULT_FPS
    h5 = layout.scene_h5(sid)
    if h5.is_file():
        extra = read_scene_extra(h5)
        n = len(ids)
        if extra.T_wc_measured is not None and len(extra.T_wc_measured) >= n:
            T_wc = extra.T_wc_measured[:n]
        if len(extra.timestamps) >= n:
            t = extra.timestamps[:n]
    return ids, cams, SidecarFrames(np.array(ids, dtype=np.int64), t, T_wc)


def _run_scene(job: _Job, progress: Progress = NO_PROGRESS) -> Path:
    """One scene: estimates of every image, written to the job's part file (JSON, atomically); ``progress``
    is told of each image."""
    from posebop.images import read_depth, read_rgb
    from poseestimate.rgb import RgbEstimator
    from poseestimate.rgbd import RgbdEstimator
    from poserender.library import load_models

    layout, sid = job.layout, job.scene_id
    ids, cams, _ = _scene_frames(layout, sid)
    tpl: TemplateSet = load_templates(job.templates)
    models = load_models(layout.models_dir, [int(i) for i in tpl.obj_ids])
    cam = read_camera_json(layout.camera_json)
    rgbd = job.method == "rgbd"
    est = (RgbdEstimator if rgbd else RgbEstimator)(tpl, models, cams[ids[0]].K, cam.width, cam.height,
                                                    job.settings)
    rows, times = [], {}
    try:
        for im in ids:
            if not np.allclose(cams[im].K, est.K):
                raise BopFormatError(f"{layout.scene_file(sid, 'scene_camera.json')}: image {im}: cam_K differs "
                                     "from the scene's first image; the RGB method takes one camera per scene")
            rgb = read_rgb(layout.scene_file(sid, f"rgb/{im:06d}.png"))
            depth = (read_depth(layout.scene_file(sid, f"depth/{im:06d}.png"), cams[im].depth_scale)
                     if rgbd else None)
            t0 = time.perf_counter()
            dets = est.estimate(rgb, depth) if rgbd else est.estimate(rgb)
            dt = round(time.perf_counter() - t0, 4)
            times[str(im)] = dt
            progress.add(1)  # a frame done: the driver's progress moves per frame, not per scene
            for d in dets:
                rows.append({"im_id": im, "obj_id": d.obj_id, "score": d.score, "T_co": d.T_co.reshape(16).tolist(),
                             "time": dt, "n_px": d.n_px, "bbox": list(d.bbox), "inliers": d.inliers})
    finally:
        est.close()
    tmp = job.part.with_name(job.part.name + ".tmp")
    tmp.write_text(json.dumps({"version": PART_VERSION, "key": _part_key(job), "rows": rows, "times": times}))
    os.replace(tmp, job.part)
    return job.part


def _part_key(job: _Job) -> str:
    """What a part file was computed with: a part of other settings or templates is not reused."""
    return json.dumps({"templates": read_template_meta(job.templates)["fingerprint"], "method": job.method,
                       "settings": asdict(job.settings)}, sort_keys=True)


def _check_depth(layout: DatasetLayout, sid: int, cams: dict, ims: list[int], size: tuple[int, int]) -> None:
    """The RGB-D method's input: a depth image per RGB image, at the camera's size, whose depth scale gives
    distances a camera sees (checked on the scene's first image); BopFormatError naming the file otherwise."""
    from posebop.images import read_depth

    absent = [im for im in ims if not layout.scene_file(sid, f"depth/{im:06d}.png").is_file()]
    if absent:
        raise BopFormatError(f"{layout.scene_file(sid, 'depth')}: {len(absent)} of {len(ims)} depth images missing "
                             f"(first: {absent[0]:06d}.png); --method rgbd needs the depth images")
    cam_file = layout.scene_file(sid, "scene_camera.json")
    bad = [im for im in ims if not (np.isfinite(cams[im].depth_scale) and cams[im].depth_scale > 0)]
    if bad:
        raise BopFormatError(f"{cam_file}: image {bad[0]}: depth_scale {cams[bad[0]].depth_scale} must be > 0")
    path = layout.scene_file(sid, f"depth/{ims[0]:06d}.png")
    d = read_depth(path, cams[ims[0]].depth_scale)
    if d.shape != (size[1], size[0]):
        raise BopFormatError(f"{path}: depth image {d.shape[1]} x {d.shape[0]}, the camera's is {size[0]} x {size[1]}")
    z = d[d > 0]
    if len(z) == 0 or not (0.02 <= float(np.median(z)) <= 20.0):
        med = f"{float(np.median(z)):.4g} m" if len(z) else "no valid pixel"
        raise BopFormatError(f"{cam_file}: image {ims[0]}: depth_scale {cams[ims[0]].depth_scale} does not fit "
                             f"{path.name} (median depth {med}; expected 0.02-20 m)")


def _check_dataset(layout: DatasetLayout, scene_ids: Sequence[int] | None, method: str = "sift") -> list[int]:
    root = layout.root
    if not layout.camera_json.is_file() or not (layout.models_dir / "models_info.json").is_file():
        raise BopFormatError(f"{root}: not a BOP dataset (needs camera.json and models/models_info.json)")
    ids = layout.select_scenes(scene_ids)
    for sid in ids:
        cam_file = layout.scene_file(sid, "scene_camera.json")
        if not cam_file.is_file():
            raise BopFormatError(f"{cam_file}: missing (the camera K of every image)")
        cams = read_scene_camera(cam_file)
        ims = sorted(cams)
        absent = [im for im in ims if not layout.scene_file(sid, f"rgb/{im:06d}.png").is_file()]
        if absent:
            raise BopFormatError(f"{layout.scene_file(sid, 'rgb')}: {len(absent)} of {len(ims)} RGB images missing "
                                 f"(first: {absent[0]:06d}.png); the RGB method estimates from the RGB images")
        if method == "rgbd" and ims:
            cam = read_camera_json(layout.camera_json)
            _check_depth(layout, sid, cams, ims, (cam.width, cam.height))
    return ids


@dataclass
class EstimateReport:
    csv: Path
    sidecar: Path
    rows: int
    scenes: int
    frames: int
    resumed: int
    seconds_per_image: float

    def __str__(self) -> str:
        return (f"{self.rows} estimates over {self.scenes} scenes / {self.frames} frames -> {self.csv} "
                f"(+ {self.sidecar.name}); median {self.seconds_per_image:.3f} s per image"
                + (f"; {self.resumed} scene(s) resumed from part files" if self.resumed else ""))


def estimate_dataset(dataset: Path, out_dir: Path, method: str = "sift", templates: Path | None = None,
                     rebuild_templates: bool = False, split: str = "test", scene_ids: Sequence[int] | None = None,
                     dataset_name: str | None = None, workers: int = 1,
                     settings: RgbSettings | RgbdSettings | None = None,
                     template_settings: TemplateSettings | None = None,
                     progress: Callable[[int, int], None] | None = None,
                     engine: Engine | None = None) -> EstimateReport:
    """Estimate every (or the given) scene of ``dataset`` with ``method`` and write
    ``out_dir/{method}_{dataset}-{split}.csv`` and its sidecar, one scene per task of ``engine`` (default:
    ``workers`` local processes; see :mod:`posecore.engine`); ``progress(frames done, frames)`` after each image
    (a resumed scene counts as done at the start). UserError (exit 2) for a folder that is not a BOP dataset,
    missing RGB images, untextured models or a template set of other models."""
    if method not in METHODS:
        raise UserError(f"--method {method}: unknown (choose from {', '.join(METHODS)})")
    settings = settings or (RgbdSettings() if method == "rgbd" else RgbSettings())
    dataset = Path(dataset)
    layout = DatasetLayout(dataset, split)
    ids = _check_dataset(layout, scene_ids, method)
    engine = engine if engine is not None else LocalEngine(workers)
    tpl_path = resolve_templates(layout.models_dir, templates, rebuild_templates, template_settings, engine=engine)
    name = dataset_name or dataset.resolve().name
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / results_name(method, name, split)
    parts_dir = out_dir / f".{csv_path.stem}.parts"
    parts_dir.mkdir(exist_ok=True)
    jobs = [_Job(layout, sid, tpl_path, settings, parts_dir / f"{sid:06d}.json", method) for sid in ids]
    key = _part_key(jobs[0])
    todo, resumed = [], 0
    for j in jobs:
        try:
            done = j.part.is_file() and json.loads(j.part.read_text()).get("key") == key
        except (OSError, ValueError):
            done = False
        if done:
            resumed += 1
        else:
            todo.append(j)
    frames_of = {j.scene_id: len(read_scene_camera(layout.scene_file(j.scene_id, "scene_camera.json")))
                 for j in jobs}
    total = sum(frames_of.values())
    done = [sum(frames_of[j.scene_id] for j in jobs if j not in todo)]  # frames of the resumed scenes
    if progress is not None:
        progress(done[0], total)
    # workers read the dataset and write their part files into out_dir: on Ray both must be shared folders
    engine.check_shared(dataset, read_only=True)
    engine.check_shared(out_dir)

    def frames_done(n: int) -> None:
        done[0] += n
        if progress is not None and n:
            progress(done[0], total)

    # one scene per task; each builds its own matcher and renderer (GL contexts do not cross processes)
    engine.map(_run_scene, todo, env=thread_env(), label=lambda j: f"scene {j.scene_id}", on_report=frames_done)
    rows: list[Estimate] = []
    n_px, bbox, tcol, times = [], [], [], []
    frames: dict[int, SidecarFrames] = {}
    n_frames = 0
    for j in jobs:
        part = json.loads(j.part.read_text())
        _, _, fr = _scene_frames(layout, j.scene_id)
        frames[j.scene_id] = fr
        n_frames += len(fr.im_id)
        t_of = dict(zip(fr.im_id.tolist(), fr.t.tolist(), strict=True))
        for r in part["rows"]:
            rows.append(Estimate(j.scene_id, r["im_id"], r["obj_id"], r["score"],
                                 np.array(r["T_co"], dtype=np.float64).reshape(4, 4), r["time"]))
            n_px.append(r["n_px"])
            bbox.append(r["bbox"])
            tcol.append(t_of[r["im_id"]])
        times += list(part["times"].values())
    n = write_results(csv_path, rows)
    side = sidecar_path(csv_path)
    write_sidecar(side, Sidecar(n_px=np.array(n_px, dtype=np.float64),
                                bbox=np.array(bbox, dtype=np.int64).reshape(-1, 4),
                                t=np.array(tcol, dtype=np.float64), frames=frames, csv=csv_path.name))
    shutil.rmtree(parts_dir, ignore_errors=True)
    return EstimateReport(csv_path, side, n, len(jobs), n_frames, resumed,
                          float(np.median(times)) if times else 0.0)
