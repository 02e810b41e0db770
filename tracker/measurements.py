"""The tracker's input: per-frame pose estimates of any estimator, as BOP results CSVs, with an optional sidecar.

Per scene and image a :class:`Frame`: time ``t`` (s), measured camera pose ``T_wc`` (4x4, camera in world, m),
the detections (:class:`tracker.types.Detection`: ``T_co`` in metres, visible pixel count ``n_px``, score) and
the CSV row index of each detection.

With the sidecar ``{csv stem}.sidecar.json`` (written by ``synth measure``; format in docs/formats.md)
``n_px``, ``t`` and ``T_wc`` come from it. Without it (a real estimator's plain BOP CSV):

- ``n_px``: area of the filled convex hull of the model's vertices projected at the *estimated* pose, clipped to
  the image (an upper bound of the visible count: occlusion is unknown);
- ``t = im_id / fps``;
- ``T_wc`` from ``scene_camera.json`` (``cam_R_w2c``, ``cam_t_w2c``), identity when absent.

Rows that are malformed or name a scene, image or object the dataset does not have are skipped and reported by
reason with their line numbers (one warning per file); when no row is usable the reader refuses (BopFormatError)
rather than tracking nothing. OpenCV is imported only to count pixels.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats.sidecar import read_sidecar, sidecar_path
from posebop.layout import DEFAULT_FPS, DatasetLayout, missing_files_error
from posebop.models import model_path, read_models_info, read_ply
from posebop.results import Estimate, read_results, summarize_problems, unknown_id_problem
from posebop.scene import foreign_camera_path, read_camera_json, read_scene_camera
from posecore.cli import check_number
from posecore.geometry import invert
from tracker.types import Detection

log = logging.getLogger("tracker")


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
        """Model vertices (m), or None when the model file is missing."""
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
    """One image of a scene as the tracker sees it: ``t`` (s), ``T_wc`` (4x4, m), detections and, per detection,
    its CSV row index (0 = first data line after the header) in ``rows`` and its file's index in ``files``."""

    scene_id: int
    im_id: int
    t: float
    T_wc: np.ndarray
    detections: tuple[Detection, ...]
    rows: tuple[int, ...] = ()
    files: tuple[int, ...] = ()


@dataclass
class MeasurementReport:
    """What was read: the CSVs, which had a sidecar, data rows, rows skipped (``problems``: per CSV the
    ``(line, reason)`` of each: malformed, or an unknown scene / image / object), rows per object id missing from
    ``models_info.json`` (among the skipped), rows of existing scenes that were not selected, and rows used."""

    files: list[Path] = field(default_factory=list)
    with_sidecar: list[Path] = field(default_factory=list)
    rows: int = 0
    skipped_rows: int = 0
    unknown_objects: dict[int, int] = field(default_factory=dict)
    problems: dict[Path, list[tuple[int, str]]] = field(default_factory=dict)
    outside_scenes: int = 0
    used: int = 0

    @property
    def derived(self) -> list[Path]:
        """CSVs read without a sidecar (n_px, t and T_wc derived)."""
        return [f for f in self.files if f not in self.with_sidecar]


def _csv_files(path: Path) -> list[Path]:
    path = Path(path)
    files = sorted(path.glob("*.csv")) if path.is_dir() else [path]
    if not files:
        raise BopFormatError(f"{path}: folder holds no *.csv results files")
    return files


def load_detections(path: Path) -> dict[tuple[int, int], list[Estimate]]:
    """Estimates per (scene_id, im_id) from a BOP results CSV, or from every ``*.csv`` in a folder. Bad rows are
    skipped and logged (posebop.results reports them with line numbers). No sidecar, no n_px."""
    out: dict[tuple[int, int], list[Estimate]] = {}
    for f in _csv_files(path):
        rows, report = read_results(f, strict=False)
        if report.skipped:
            log.warning("%s: skipped %d bad rows\n%s", f, report.skipped, report.summary())
        for e in rows:
            out.setdefault((e.scene_id, e.im_id), []).append(e)
    return out


def _check_sidecar_frames(path: Path, side, cams: Mapping[int, Mapping]) -> None:
    """BopFormatError naming the sidecar when its frames are not those of the dataset's scenes (a sidecar of
    another dataset next to a CSV of the same length): images the scene lacks, or another camera path."""
    for sid, fr in sorted(side.frames.items()):
        if sid not in cams:
            continue  # a scene not selected (or not in the dataset: its rows are reported as unknown)
        why = foreign_camera_path(cams[sid], fr.im_id, fr.T_wc)
        if why is not None:
            made = side.sim.get("dataset") if side.sim else None
            made_for = f" (written by synth measure for dataset {made})" if isinstance(made, str) else ""
            raise BopFormatError(f"{path}: frames of scene {sid}: {why}: the sidecar of another dataset"
                                 f"{made_for}? Remove it to derive n_px, t and T_wc from this dataset")


def read_measurements(dataset: Path, detections: Path, split: str = "test", fps: float = DEFAULT_FPS,
                      scene_ids: Sequence[int] | None = None, pixels: PixelCounter | None = None,
                      use_sidecar: bool = True) -> tuple[dict[int, list[Frame]], MeasurementReport]:
    """Frames per scene (every image of ``scene_camera.json``, in image order) of ``dataset`` with the estimates
    of ``detections`` (a results CSV or a folder of them) and a report. See the module docstring for where
    ``n_px``, ``t`` and ``T_wc`` come from."""
    check_number("fps", fps, 0.0, lo_open=True)
    layout = DatasetLayout(Path(dataset), split)
    scenes = layout.select_scenes(scene_ids)
    files = _csv_files(detections)
    missing = layout.missing_files(scenes, ("scene_camera.json",),
                                   [layout.camera_json, layout.models_dir / "models_info.json"])
    if missing:
        raise missing_files_error(missing, "to track")
    infos = read_models_info(layout.models_dir / "models_info.json")
    if pixels is None:
        cam = read_camera_json(layout.camera_json)
        pixels = PixelCounter(layout.models_dir, cam.width, cam.height)
    cams = {sid: read_scene_camera(layout.scene_file(sid, "scene_camera.json")) for sid in scenes}
    other_scenes = set(layout.scene_ids()) - set(scenes)
    report = MeasurementReport()
    per_image: dict[tuple[int, int], list[tuple[Estimate, float | None, int, int]]] = {}
    side_frames: dict[int, dict[int, tuple[float, np.ndarray]]] = {}
    file_rows: dict[Path, int] = {}
    for fi, f in enumerate(files):
        report.files.append(f)
        rows, rr = read_results(f, strict=False)
        problems = list(rr.problems)
        report.rows += len(rows) + rr.skipped
        file_rows[f] = len(rows) + rr.skipped
        idx = [n - 2 for n in rr.kept_lines]  # row index = line number - 2
        side = None
        sp = sidecar_path(f)
        if use_sidecar and sp.is_file():
            try:
                side = read_sidecar(sp, n_rows=len(rows) + rr.skipped)
            except ValueError as exc:
                log.warning("%s; ignoring the sidecar (n_px, t and T_wc derived instead)", exc)
        if side is not None:
            _check_sidecar_frames(sp, side, cams)
            report.with_sidecar.append(f)
            for sid, fr in side.frames.items():
                d = side_frames.setdefault(sid, {})
                for k in range(len(fr.im_id)):
                    d.setdefault(int(fr.im_id[k]), (float(fr.t[k]), fr.T_wc[k]))
        for e, r, line_no in zip(rows, idx, rr.kept_lines, strict=True):
            if e.scene_id in other_scenes:  # a scene of the dataset that was not asked for: not a problem
                report.outside_scenes += 1
                continue
            why = unknown_id_problem(e, cams, infos)
            if why is not None:
                problems.append((line_no, why))
                if e.obj_id not in infos and e.scene_id in cams and e.im_id in cams[e.scene_id]:
                    report.unknown_objects[e.obj_id] = report.unknown_objects.get(e.obj_id, 0) + 1
                continue
            n_px = float(side.n_px[r]) if side is not None else None
            per_image.setdefault((e.scene_id, e.im_id), []).append((e, n_px, r, fi))
            report.used += 1
        report.problems[f] = sorted(problems)
        report.skipped_rows += len(problems)
    if report.used == 0:
        raise BopFormatError(_nothing_usable(Path(detections), report, scenes))
    for f, problems in report.problems.items():
        if problems:
            log.warning("%s: skipped %d of %d rows:\n  %s", f, len(problems), file_rows[f],
                        "\n  ".join(summarize_problems(problems)))
    out = _assemble_frames(scenes, cams, side_frames, per_image, pixels, fps)
    return out, report


def _assemble_frames(scenes: Sequence[int], cams: dict, side_frames: dict[int, dict[int, tuple[float, np.ndarray]]],
                     per_image: dict, pixels: PixelCounter, fps: float) -> dict[int, list[Frame]]:
    """Every image of each scene as a Frame: its time and camera from the sidecar when it has them, else
    ``im_id / fps`` and ``scene_camera.json``; its detections with the sidecar's pixel counts or ``pixels``."""
    out: dict[int, list[Frame]] = {}
    for sid in scenes:
        sf = side_frames.get(sid, {})
        frames = []
        for im_id in sorted(cams[sid]):
            cam = cams[sid][im_id]
            if im_id in sf:
                t, T_wc = sf[im_id]
            else:
                t, T_wc = im_id / fps, (np.eye(4) if cam.T_cw is None else invert(cam.T_cw))
            items = per_image.get((sid, im_id), [])
            dets = tuple(Detection(e.obj_id, e.T_co, n if n is not None else pixels(e.obj_id, e.T_co, cam.K),
                                   e.score) for e, n, _, _ in items)
            frames.append(Frame(sid, im_id, float(t), T_wc, dets, tuple(r for _, _, r, _ in items),
                                tuple(fi for _, _, _, fi in items)))
        out[sid] = frames
    return out


def _nothing_usable(detections: Path, report: MeasurementReport, scenes: Sequence[int]) -> str:
    """One line: why no estimate of ``detections`` can be tracked."""
    where = report.files[0] if len(report.files) == 1 else detections
    if report.rows == 0:
        return f"{where}: no estimates (only the header)"
    parts = []
    if report.skipped_rows:
        tagged = [(n, msg if len(report.files) == 1 else f"{f.name}: {msg}")
                  for f, problems in report.problems.items() for n, msg in problems]
        parts.append(f"{report.skipped_rows} skipped: " + "; ".join(summarize_problems(tagged, 3, 3)))
    if report.outside_scenes:
        parts.append(f"{report.outside_scenes} for other scenes than {', '.join(map(str, scenes))}")
    return f"{where}: none of the {report.rows} rows is usable ({'; '.join(parts)})"


def scene_frames(layout: DatasetLayout, scene_id: int, detections: Mapping[tuple[int, int], list[Estimate]],
                 fps: float, pixels: PixelCounter) -> Iterator[Frame]:
    """Frames of one scene from already loaded estimates, without a sidecar (n_px from the projection, t =
    im_id / fps, T_wc from ``scene_camera.json``); estimates of objects without a model file get n_px 0."""
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    for im_id in sorted(cams):
        cam = cams[im_id]
        T_wc = np.eye(4) if cam.T_cw is None else invert(cam.T_cw)
        dets = tuple(Detection(e.obj_id, e.T_co, pixels(e.obj_id, e.T_co, cam.K), e.score)
                     for e in detections.get((scene_id, im_id), []))
        yield Frame(scene_id, im_id, im_id / fps, T_wc, dets)
