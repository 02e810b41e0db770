"""Offline runs on a BOP dataset: per-frame estimates in, tracked BOP results and trajectories (HDF5) out.

The input is read by :func:`tracker.measurements.read_measurements`: with a sidecar (docs/formats.md)
the visible pixel counts, timestamps and measured camera poses come from it; without one ``n_px`` is derived
from the model's projection at the estimated pose, ``t = im_id / fps`` and ``T_wc`` from ``scene_camera.json``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats.tracks import SceneTracks, TrackRecord, TracksWriter
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.models import read_models_info
from posebop.results import Estimate, write_results
from posebop.scene import read_targets, scene_instances
from posecore import engine as engines
from posecore.cli import check_output_path
from posecore.geometry import invert
from tracker.config import TrackerConfig
from tracker.measurements import Frame, PixelCounter, load_detections, read_measurements, scene_frames
from tracker.tracker import Tracker
from tracker.types import TrackState

__all__ = ["Frame", "PixelCounter", "RunSummary", "load_detections", "read_scene_instances", "run_dataset",
           "scene_frames"]

log = logging.getLogger("tracker")


@dataclass
class _TrackLog:
    obj_id: int
    im_id: list = field(default_factory=list)
    t: list = field(default_factory=list)
    T_wo: list = field(default_factory=list)
    cov: list = field(default_factory=list)
    valid: list = field(default_factory=list)
    confident: list = field(default_factory=list)
    score: list = field(default_factory=list)
    measured: list = field(default_factory=list)

    def add(self, im_id: int, s: TrackState) -> None:
        self.im_id.append(im_id)
        self.t.append(s.t)
        self.T_wo.append(s.T_wo)
        self.cov.append(s.cov)
        self.valid.append(s.valid)
        self.confident.append(s.confident)
        self.score.append(s.score)
        self.measured.append(s.t_last == s.t)

    def record(self, track_id: int) -> TrackRecord:
        return TrackRecord(track_id, self.obj_id, np.array(self.im_id, dtype=np.int64), np.array(self.t),
                           np.array(self.T_wo), np.array(self.cov), np.array(self.valid, dtype=bool),
                           np.array(self.confident, dtype=bool), np.array(self.measured, dtype=bool),
                           np.array(self.score))


@dataclass
class RunSummary:
    """What ``run_dataset`` did: counts, update latencies (s), the tracker's input statistics per scene and the
    reader's report (``tracker.measurements.MeasurementReport``)."""

    frames: int = 0
    estimates_in: int = 0
    estimates_out: int = 0
    update_times: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    measurements: object = None


@dataclass
class _SceneRun:
    """One scene's tracking (an engine task's result): the trajectories, the output rows, update times (s)."""

    tracks: SceneTracks
    rows: list[Estimate]
    update_times: list[float]
    stats: dict


def _track_scene(job: tuple, progress: engines.Progress = engines.NO_PROGRESS) -> _SceneRun:
    """Track one scene's frames with a fresh tracker (one engine task; the scenes are independent), telling
    ``progress`` of each frame."""
    sid, frames, config, infos, instances = job
    tracker = Tracker(config, infos, instances)
    logs: dict[int, _TrackLog] = {}
    cam_T: list[np.ndarray] = []
    cam_im: list[int] = []
    rows: list[Estimate] = []
    times: list[float] = []
    for fr in frames:
        t0 = time.perf_counter()
        tracker.update(fr.t, fr.T_wc, fr.detections)
        dt = time.perf_counter() - t0
        times.append(dt)
        progress.add(1)
        states = tracker.predict(fr.t)
        T_cw = invert(fr.T_wc)
        cam_T.append(fr.T_wc)
        cam_im.append(fr.im_id)
        for s in states:
            logs.setdefault(s.track_id, _TrackLog(s.obj_id)).add(fr.im_id, s)
            if s.valid:
                rows.append(Estimate(sid, fr.im_id, s.obj_id, s.score, T_cw @ s.T_wo, dt))
    tracks = SceneTracks(sid, np.array(cam_im, dtype=np.int64), np.array(cam_T).reshape(-1, 4, 4),
                         {tid: lg.record(tid) for tid, lg in logs.items()}, dict(tracker.stats))
    return _SceneRun(tracks, rows, times, dict(tracker.stats))


def run_dataset(dataset: Path, detections_path: Path, config: TrackerConfig, out_csv: Path, fps: float = DEFAULT_FPS,
                split: str = "test", scene_ids: list[int] | None = None, h5_path: Path | None = None,
                progress: Callable[[int, int], None] | None = None,
                engine: engines.Engine | None = None, scene_instances: bool = False) -> RunSummary:
    """Track every scene of ``dataset`` and write BOP results (``out_csv``: score = tracker's score, time =
    update wall time per image) and an HDF5 file (default: ``out_csv`` with suffix ``.h5``) holding, per scene
    and track, the per-frame trajectory ``T_wo`` (N,4,4; m), covariance ``cov`` (N,6,6; [omega; v], object
    frame), ``valid``, ``confident``, ``score``, ``measured``, ``t`` (s) and ``im_id`` (posebop.formats.tracks).

    ``engine`` tracks one scene per task (default: in this process); this process reads the inputs and writes
    the outputs, so only the tracker's work moves. ``progress(frames done, frames in all)`` is called as frames
    are tracked. ``scene_instances``: output no more tracks of a label than the scene holds instances of it, as
    the dataset's targets list (``test_targets_bop19.json``) says (``Tracker``'s ``instances``)."""

    h5_path = Path(h5_path) if h5_path is not None else Path(out_csv).with_suffix(".h5")
    for p in (Path(out_csv), h5_path):
        check_output_path(p, "out")
    layout = DatasetLayout(Path(dataset), split)
    frames_by_scene, mreport = read_measurements(dataset, detections_path, split=split, fps=fps,
                                                 scene_ids=scene_ids)
    scenes = list(frames_by_scene)
    infos = read_models_info(layout.models_dir / "models_info.json")
    instances = read_scene_instances(layout) if scene_instances else None
    summary = RunSummary(estimates_in=sum(len(fr.detections) for v in frames_by_scene.values() for fr in v),
                         measurements=mreport)
    total_frames = sum(len(v) for v in frames_by_scene.values())

    def frames_done(n: int) -> None:
        summary.frames += n
        if progress is not None and n:
            progress(summary.frames, total_frames)

    engine = engine if engine is not None else engines.LocalEngine(1)
    jobs = [(sid, frames_by_scene[sid], config, infos, None if instances is None else instances.get(sid, {}))
            for sid in scenes]
    runs = engine.map(_track_scene, jobs,
                      env=engines.thread_env(1), label=lambda job: f"scene {job[0]}", on_report=frames_done)
    summary.frames = total_frames
    out_rows: list[Estimate] = []
    Path(out_csv).parent.mkdir(parents=True, exist_ok=True)
    h5_path.parent.mkdir(parents=True, exist_ok=True)
    with TracksWriter(h5_path, config.to_dict()) as h5:  # renamed into place when complete
        for sid, run in zip(scenes, runs, strict=True):
            h5.write_scene(run.tracks)
            summary.update_times += run.update_times
            summary.stats[sid] = run.stats
            out_rows += run.rows
    summary.estimates_out = write_results(Path(out_csv), out_rows)
    return summary


def read_scene_instances(layout: DatasetLayout) -> dict[int, dict[int, int]]:
    """scene_id -> {obj_id: instances} from the dataset's targets list (``posebop.scene.scene_instances``);
    ``BopFormatError`` naming the file when it is missing."""
    path = layout.targets_json
    if not path.is_file():
        raise BopFormatError(f"{path}: no targets list (needed for the scenes' instance counts)")
    return scene_instances(read_targets(path))
