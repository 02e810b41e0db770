"""Offline runs on a BOP dataset: per-frame estimates in, tracked BOP results and trajectories (HDF5) out.

Frames: time ``t = im_id / fps`` (s); camera pose ``T_wc`` from ``scene_camera.json`` (``cam_R_w2c``,
``cam_t_w2c``), identity when absent. The visible pixel count of each estimate is the area of the convex hull
of the model's projected vertices at the estimated pose, clipped to the image (a stand-in until the sidecar
format of a later issue exists). OpenCV is imported only here.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bop.layout import DatasetLayout
from bop.models import model_path, read_models_info, read_ply
from bop.poses import invert
from bop.results import Estimate, read_results, write_results
from bop.scene import read_camera_json, read_scene_camera
from tracker.config import TrackerConfig
from tracker.tracker import Tracker
from tracker.types import Detection, TrackState

log = logging.getLogger("tracker")


def load_detections(path: Path) -> dict[tuple[int, int], list[Estimate]]:
    """Estimates per (scene_id, im_id) from a BOP results CSV, or from every ``*.csv`` in a folder. Bad rows are
    skipped and logged (bop.results reports them with line numbers)."""
    path = Path(path)
    files = sorted(path.glob("*.csv")) if path.is_dir() else [path]
    if not files:
        raise FileNotFoundError(f"{path}: no *.csv files")
    out: dict[tuple[int, int], list[Estimate]] = {}
    for f in files:
        rows, report = read_results(f, strict=False)
        if report.skipped:
            log.warning("%s: skipped %d bad rows\n%s", f, report.skipped, report.summary())
        for e in rows:
            out.setdefault((e.scene_id, e.im_id), []).append(e)
    return out


class PixelCounter:
    """Visible pixel count of a model at a pose: filled convex hull of the projected vertices inside the image.

    Models are read once per instance (vertices in metres, subsampled to ``max_vertices``); results are cached
    per (obj_id, rounded pose, K)."""

    def __init__(self, models_dir: Path, width: int, height: int, max_vertices: int = 2000):
        self.models_dir = Path(models_dir)
        self.width, self.height = int(width), int(height)
        self.max_vertices = max_vertices
        self._verts: dict[int, np.ndarray | None] = {}
        self._cache: dict[tuple, float] = {}

    def vertices(self, obj_id: int) -> np.ndarray | None:
        if obj_id not in self._verts:
            p = model_path(self.models_dir, obj_id)
            if p.is_file():
                v = read_ply(p).vertices
                if len(v) > self.max_vertices:
                    v = v[np.linspace(0, len(v) - 1, self.max_vertices).astype(int)]
                self._verts[obj_id] = v
            else:
                self._verts[obj_id] = None
        return self._verts[obj_id]

    def __call__(self, obj_id: int, T_co: np.ndarray, K: np.ndarray) -> float:
        key = (obj_id, np.round(T_co, 6).tobytes(), np.asarray(K).tobytes())
        if key in self._cache:
            return self._cache[key]
        n = self._count(obj_id, T_co, K)
        self._cache[key] = n
        return n

    def _count(self, obj_id: int, T_co: np.ndarray, K: np.ndarray) -> float:
        import cv2

        v = self.vertices(obj_id)
        if v is None or not np.all(np.isfinite(T_co)):
            return 0.0
        X = v @ T_co[:3, :3].T + T_co[:3, 3]
        X = X[X[:, 2] > 1e-6]
        if len(X) < 3:
            return 0.0
        uv = (X @ np.asarray(K).T)[:, :2] / X[:, 2:3]
        lim = 4.0 * max(self.width, self.height)
        uv = np.clip(uv, -lim, lim)
        hull = cv2.convexHull(np.round(uv).astype(np.int32))
        mask = np.zeros((self.height, self.width), dtype=np.uint8)
        cv2.fillConvexPoly(mask, hull, 1)
        return float(np.count_nonzero(mask))


@dataclass(frozen=True)
class Frame:
    """One image of a scene as the tracker sees it."""

    scene_id: int
    im_id: int
    t: float
    T_wc: np.ndarray
    detections: tuple[Detection, ...]


def scene_frames(layout: DatasetLayout, scene_id: int, detections: Mapping[tuple[int, int], list[Estimate]],
                 fps: float, pixels: PixelCounter) -> Iterator[Frame]:
    """Frames of one scene in image order (every image of ``scene_camera.json``)."""
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    for im_id in sorted(cams):
        cam = cams[im_id]
        T_wc = np.eye(4) if cam.T_cw is None else invert(cam.T_cw)
        dets = tuple(Detection(e.obj_id, e.T_co, pixels(e.obj_id, e.T_co, cam.K), e.score)
                     for e in detections.get((scene_id, im_id), []))
        yield Frame(scene_id, im_id, im_id / fps, T_wc, dets)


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


@dataclass
class RunSummary:
    """What ``run_dataset`` did: counts, update latencies (s) and the tracker's input statistics per scene."""

    frames: int = 0
    estimates_in: int = 0
    estimates_out: int = 0
    update_times: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)


def run_dataset(dataset: Path, detections_path: Path, config: TrackerConfig, out_csv: Path, fps: float = 30.0,
                split: str = "test", scene_ids: list[int] | None = None, h5_path: Path | None = None) -> RunSummary:
    """Track every scene of ``dataset`` and write BOP results (``out_csv``: score = tracker's score, time =
    update wall time per image) and an HDF5 file (default: ``out_csv`` with suffix ``.h5``) holding, per scene
    and track, the per-frame trajectory ``T_wo`` (N,4,4; m), covariance ``cov`` (N,6,6; [omega; v], object
    frame), ``valid``, ``confident``, ``score``, ``measured``, ``t`` (s) and ``im_id``."""
    import h5py

    layout = DatasetLayout(Path(dataset), split)
    infos = read_models_info(layout.models_dir / "models_info.json")
    cam = read_camera_json(layout.camera_json)
    pixels = PixelCounter(layout.models_dir, cam.width, cam.height)
    dets = load_detections(detections_path)
    summary = RunSummary(estimates_in=sum(len(v) for v in dets.values()))
    out_rows: list[Estimate] = []
    h5_path = Path(h5_path) if h5_path is not None else Path(out_csv).with_suffix(".h5")
    scenes = scene_ids if scene_ids is not None else layout.scene_ids()
    with h5py.File(h5_path, "w") as h5:
        h5.attrs["config"] = repr(config.to_dict())
        h5.attrs["units"] = "metres, radians, seconds; cov in GTSAM [omega; v] order, object frame"
        for sid in scenes:
            tracker = Tracker(config, infos)
            logs: dict[int, _TrackLog] = {}
            cam_T: list[np.ndarray] = []
            cam_im: list[int] = []
            for fr in scene_frames(layout, sid, dets, fps, pixels):
                t0 = time.perf_counter()
                tracker.update(fr.t, fr.T_wc, fr.detections)
                dt = time.perf_counter() - t0
                summary.update_times.append(dt)
                summary.frames += 1
                states = tracker.predict(fr.t)
                T_cw = invert(fr.T_wc)
                cam_T.append(fr.T_wc)
                cam_im.append(fr.im_id)
                for s in states:
                    logs.setdefault(s.track_id, _TrackLog(s.obj_id)).add(fr.im_id, s)
                    if s.valid:
                        out_rows.append(Estimate(sid, fr.im_id, s.obj_id, s.score, T_cw @ s.T_wo, dt))
            g = h5.create_group(f"scene_{sid:06d}")
            g.create_dataset("camera/im_id", data=np.array(cam_im, dtype=np.int64))
            g.create_dataset("camera/T_wc", data=np.array(cam_T).reshape(-1, 4, 4))
            for tid, lg in logs.items():
                tg = g.create_group(f"track_{tid:06d}")
                tg.attrs["obj_id"] = lg.obj_id
                tg.attrs["track_id"] = tid
                tg.create_dataset("im_id", data=np.array(lg.im_id, dtype=np.int64))
                tg.create_dataset("t", data=np.array(lg.t))
                tg.create_dataset("T_wo", data=np.array(lg.T_wo))
                tg.create_dataset("cov", data=np.array(lg.cov))
                for name in ("valid", "confident", "measured"):
                    tg.create_dataset(name, data=np.array(getattr(lg, name), dtype=bool))
                tg.create_dataset("score", data=np.array(lg.score))
            g.attrs["stats"] = repr(dict(tracker.stats))
            summary.stats[sid] = dict(tracker.stats)
    summary.estimates_out = write_results(Path(out_csv), out_rows)
    return summary
