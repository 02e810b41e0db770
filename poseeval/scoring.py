"""BOP19 scoring of results files against a dataset: average recall (AR) as bop_toolkit, and precision.

Protocol (bop_toolkit ``eval_bop19_pose.py`` + ``eval_calc_errors.py`` + ``eval_calc_scores.py``):

- Targets: ``targets='all'`` (default, the paper's setting): every GT instance with ``visib_fract >= visib_min``
  (default 0.05) in every image; ``targets='bop19'``: ``test_targets_bop19.json`` (there ``visib_min`` is not used:
  the valid GTs are the ``inst_count`` most visible instances, bop_toolkit's ``visib_gt_min = -1``).
- Per target (image, object): the estimates of that object in that image are sorted by score and the top
  ``n_top = inst_count`` are evaluated against the valid GT instances of that object with each metric of
  :mod:`poseeval.metrics`: VSD (delta 15 mm, tau 0.05..0.5 x diameter, thresholds 0.05..0.5: 100 combinations),
  MSSD (thresholds 0.05..0.5 x diameter), MSPD (thresholds 5..50 px x width / 640), with bop_toolkit's shortcuts
  (VSD error 1 when the projected bounding spheres do not overlap, MSSD inf when the centres are a diameter or more
  apart). Greedy matching: :mod:`poseeval.matching`.
- Recall per threshold = matched GT / #valid GT; AR_metric = mean over its thresholds; AR = mean over the metrics.

Precision (the paper's addition) = matched estimates / submitted estimates, with the same errors, thresholds and
matches; precision_metric = mean over its thresholds, precision = mean over the metrics (a mean precision over
thresholds, not BOP/COCO's average precision, the area under a precision-recall curve). *Submitted* estimates are
all rows of the results file for the evaluated images (every image of the evaluated scenes with ``targets='all'``;
the images in the targets file with ``'bop19'``), whatever their object, except rows that can stand for an
insufficiently visible instance: per (image, object), of the estimates beyond the evaluated top ``inst_count``, up
to as many as there are GT instances of that object below the visibility threshold are *ignored* (neither true nor
false positives, like bop_toolkit's detection mode ignores detections of GTs below visib_gt_min). Everything else
that is not matched is a false positive: estimates of objects absent from the image, and estimates beyond
inst_count (duplicates).
Rows for images outside the evaluated set are counted as ``not_evaluated`` and do not enter precision.

Units: poses in metres in the API; errors are computed in millimetres as bop_toolkit does.
"""

from __future__ import annotations

import atexit
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.results import Estimate, read_results, unknown_id_problem
from posebop.scene import Target
from posecore.cli import check_number
from posecore.engine import Engine, LocalEngine, thread_env
from poseeval import errors as E
from poseeval.dataset import EvalDataset, EvalModel, SceneData
from poseeval.matching import match_greedy, top_estimates, valid_gt_mask
from poseeval.metrics import METRICS as METRIC_REGISTRY
from poseeval.metrics import headline_metrics, metric, mm
from poserender.backend import ensure_backend

METRICS = headline_metrics()  # the default: the headline metrics (a registered one joins only when asked for)

log = logging.getLogger("poseeval")


def metric_thresholds(name: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``(thresholds (n_c,), error column per threshold or None)`` of a registered metric (ValueError
    otherwise); VSD has tau-major 10 x 10 combinations."""
    return metric(name).thresholds()


@dataclass(frozen=True)
class EvalSettings:
    """Evaluation options. ``scene_ids`` None = every scene of the split; ``workers``: processes for scenes;
    ``strict``: a bad results row raises instead of being skipped and reported."""

    visib_min: float = 0.05
    targets: str = "all"
    metrics: tuple[str, ...] = METRICS
    vsd_delta_mm: float = E.VSD_DELTA_MM
    scene_ids: tuple[int, ...] | None = None
    split: str = "test"
    workers: int = 1
    strict: bool = False

    def __post_init__(self) -> None:
        check_number("visib_min", self.visib_min, 0.0, 1.0)
        check_number("workers", self.workers, 1)
        if not self.metrics:  # AR would be the mean of nothing (nan)
            raise ValueError(f"no metric given; choose from {', '.join(METRIC_REGISTRY)}")
        for m in self.metrics:
            metric_thresholds(m)
        if self.targets not in ("all", "bop19"):
            raise ValueError(f"targets must be 'all' or 'bop19', got '{self.targets}'")


@dataclass
class Tally:
    """Counts for one (scene, object): valid GT targets, submitted estimates, true positives per threshold."""

    targets: int = 0
    submitted: int = 0
    tp: dict[str, np.ndarray] = field(default_factory=dict)

    def add(self, other: Tally) -> None:
        self.targets += other.targets
        self.submitted += other.submitted
        for m, v in other.tp.items():
            self.tp[m] = self.tp[m] + v if m in self.tp else v.copy()


@dataclass
class EstimateSet:
    """Estimates of one results file in one scene, as arrays: ``T_co`` (n, 4, 4) in metres."""

    im_id: np.ndarray
    obj_id: np.ndarray
    score: np.ndarray
    T_co: np.ndarray

    @classmethod
    def from_estimates(cls, ests: Sequence[Estimate]) -> EstimateSet:
        n = len(ests)
        return cls(np.array([e.im_id for e in ests], dtype=np.int64).reshape(n),
                   np.array([e.obj_id for e in ests], dtype=np.int64).reshape(n),
                   np.array([e.score for e in ests], dtype=np.float64).reshape(n),
                   np.array([e.T_co for e in ests], dtype=np.float64).reshape(n, 4, 4))


@dataclass
class SceneTally:
    tallies: dict[int, Tally]
    counts: dict[str, int]


@dataclass
class FileResult:
    """Scores of one results file. ``tallies[(scene_id, obj_id)]``; ``counts``: rows read, skipped (bad),
    not_evaluated (images outside the evaluated set), evaluated (top inst_count), beyond_top, ignored,
    submitted, targets_without_model (GT targets left out: their object has no model); ``problems``: (line,
    message) of skipped rows."""

    name: str
    path: str
    metrics: tuple[str, ...]
    tallies: dict[tuple[int, int], Tally]
    counts: dict[str, int]
    problems: list[tuple[int, str]]

    def _total(self, keys) -> Tally:
        t = Tally(tp={m: np.zeros(len(metric_thresholds(m)[0]), dtype=np.int64) for m in self.metrics})
        for k in keys:
            t.add(self.tallies[k])
        return t

    @staticmethod
    def _rates(t: Tally, metrics, undefined) -> dict:
        out: dict = {}
        ars, aps = [], []
        for m in metrics:
            tp = t.tp[m].astype(np.float64)
            ar = float(np.mean(tp / t.targets)) if t.targets else undefined
            ap = float(np.mean(tp / t.submitted)) if t.submitted else undefined
            out[f"AR_{m}"], out[f"precision_{m}"] = ar, ap
            ars.append(ar)
            aps.append(ap)
        out["AR"] = float(np.mean(ars)) if all(a is not None for a in ars) else None
        out["precision"] = float(np.mean(aps)) if all(a is not None for a in aps) else None
        out["targets"], out["submitted"] = int(t.targets), int(t.submitted)
        return out

    def summary(self) -> dict:
        """Overall AR / precision (0 when undefined, as bop_toolkit's calc_recall), per metric, and per-object and
        per-scene breakdowns (None when undefined); recall/precision per threshold in ``curves``."""
        keys = list(self.tallies)
        total = self._total(keys)
        out = self._rates(total, self.metrics, 0.0)
        out["curves"] = {}
        for m in self.metrics:
            tp = total.tp[m].astype(np.float64)
            out["curves"][m] = {
                "recall": (tp / total.targets if total.targets else tp * 0).tolist(),
                "precision": (tp / total.submitted if total.submitted else tp * 0).tolist(),
            }
        objs = sorted({o for _, o in keys})
        scenes = sorted({s for s, _ in keys})
        out["per_object"] = {o: self._rates(self._total([k for k in keys if k[1] == o]), self.metrics, None)
                             for o in objs}
        out["per_scene"] = {s: self._rates(self._total([k for k in keys if k[0] == s]), self.metrics, None)
                            for s in scenes}
        return out


# ----------------------------------------------------------------------------------------------------------
# Reading and checking results files


def load_results(path: Path, known_images: dict[int, set[int]], known_objects: set[int],
                 strict: bool = False) -> tuple[list[Estimate], list[tuple[int, str]]]:
    """Read a results CSV and check it against the dataset: malformed rows, NaN, non-rotations (posebop.results),
    and unknown scene / image / object ids. Bad rows raise BopFormatError with the line number when ``strict``,
    else are skipped and returned as ``(line, message)``."""
    ests, report = read_results(path, strict=strict)
    lines = report.kept_lines
    problems = list(report.problems)
    kept = []
    for line_no, e in zip(lines, ests, strict=True):
        msg = unknown_id_problem(e, known_images, known_objects)
        if msg is None:
            kept.append(e)
        elif strict:
            raise BopFormatError(f"{path}: line {line_no}: {msg}")
        else:
            problems.append((line_no, msg))
    problems.sort()
    return kept, problems


# ----------------------------------------------------------------------------------------------------------
# Per-scene evaluation (runs in worker processes)

class ScoringCache:
    """What one process keeps between scenes and :func:`evaluate` calls: each dataset's models, one depth renderer
    per (models, image size), and the depth renders of GT poses, keyed by everything a render depends on
    (renderer, object, pose, intrinsics), so every results file and every later call scored on a scene reuses
    them, within ``max_render_bytes`` (a scene of 351 frames of 640x480 with 4-5 objects holds ~140 MB of GT crops).
    :meth:`close` frees the renderers' GL contexts."""

    def __init__(self, max_render_bytes: int = 1 << 30) -> None:
        self.max_render_bytes = int(max_render_bytes)
        self._models: dict[tuple, dict[int, EvalModel]] = {}
        self._renderers: dict[tuple, object] = {}
        self._renders: dict[tuple, tuple[np.ndarray, tuple[int, int, int, int]] | None] = {}
        self._bytes = 0
        self.hits = self.misses = 0

    @staticmethod
    def _models_key(ds: EvalDataset) -> tuple:
        info = ds.models_root / "models_info.json"  # a rewritten dataset at the same path is a new one
        st = info.stat()
        return (str(ds.models_root), st.st_mtime_ns, st.st_size)

    def models(self, ds: EvalDataset) -> dict[int, EvalModel]:
        """Every model of the dataset, loaded once."""
        key = self._models_key(ds)
        if key not in self._models:
            self._models[key] = ds.load_models()
        return self._models[key]

    def renderer(self, ds: EvalDataset, width: int, height: int) -> tuple[tuple, object]:
        """``(key, renderer)``: one depth renderer per dataset and image size, holding every object."""
        key = (*self._models_key(ds), width, height)
        if key not in self._renderers:
            from poserender.alone import ModelDepthRenderer, RenderMesh

            self._renderers[key] = ModelDepthRenderer(
                {o: RenderMesh(m.vertices_m, m.faces) for o, m in self.models(ds).items()}, width, height)
        return key, self._renderers[key]

    def gt_render(self, ren_key: tuple, ren, obj_id: int, T_co: np.ndarray, K: np.ndarray):
        """``ren.render_cropped(obj_id, T_co, K)``, made once. Crops are stored as float32, which is exact: the
        renderer's depths are float32 values."""
        key = (ren_key, int(obj_id), np.asarray(T_co, dtype=np.float64).tobytes(),
               np.asarray(K, dtype=np.float64).tobytes())
        if key in self._renders:
            self.hits += 1
            hit = self._renders[key]
            return None if hit is None else (hit[0].astype(np.float64), hit[1])
        self.misses += 1
        res = ren.render_cropped(obj_id, T_co, K)
        stored = None if res is None else (res[0].astype(np.float32), res[1])
        size = 0 if stored is None else stored[0].nbytes
        if self._bytes + size > self.max_render_bytes:
            # full: drop the renders of other renderers (another dataset) if any, else keep what is kept (a
            # least-recently-used eviction would evict everything when a pass scans more than fits)
            for k in [k for k in self._renders if k[0] != ren_key]:
                old = self._renders.pop(k)
                self._bytes -= 0 if old is None else old[0].nbytes
        if self._bytes + size <= self.max_render_bytes:
            self._renders[key] = stored
            self._bytes += size
        return res

    def close(self) -> None:
        """Free the GL contexts and drop everything kept."""
        for ren in self._renderers.values():
            ren.close()
        self._renderers.clear()
        self._models.clear()
        self._renders.clear()
        self._bytes = 0

    def __enter__(self) -> ScoringCache:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_PROCESS_CACHE: list[ScoringCache] = []  # the one cache of this process (a worker keeps it between tasks)


def process_cache() -> ScoringCache:
    """This process's :class:`ScoringCache`, made on first use and closed when the process exits."""
    if not _PROCESS_CACHE:
        cache = ScoringCache()
        atexit.register(cache.close)
        _PROCESS_CACHE.append(cache)
    return _PROCESS_CACHE[0]


def _read_depth_raw(path: Path) -> np.ndarray:
    import cv2

    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise BopFormatError(f"{path}: depth must be a readable single-channel uint16 PNG")
    return raw


_TILE = 64  # pixels: the scene depth's conversion to ray distances, made per tile of this side on demand


@dataclass
class ImageEval:
    """Per-image state of the error computation (what :mod:`poseeval.metrics` reads): the scene depth (read
    once, :meth:`depth_crop`) and GT renders (made once)."""

    ds: EvalDataset
    scene: object
    scene_id: int
    im_id: int
    K: np.ndarray
    ren: object
    settings: EvalSettings
    ths: dict
    mspd_scale: float
    depth_raw: np.ndarray | None = None
    cache: ScoringCache | None = None
    ren_key: tuple = ()
    _distance: np.ndarray | None = None  # the scene depth as distance along the ray (mm), tiles made on demand
    _tiles_done: np.ndarray | None = None
    _gt_distance: dict = field(default_factory=dict)

    def test_distance(self, window: tuple[int, int, int, int]) -> np.ndarray:
        """The scene depth as distance along the ray (mm, float64) over ``window`` = (u0, v0, w, h) of this image,
        its PNG read on first use. Converted in tiles of ``_TILE`` pixels, each once (the VSD windows of every
        estimate overlap, and cover a few % of the image): per pixel the same values as converting the window."""
        if self._distance is None:
            if self.depth_raw is None:
                self.depth_raw = _read_depth_raw(self.ds.layout.depth(self.scene_id, self.im_id))
            h_im, w_im = self.depth_raw.shape
            self._distance = np.zeros((h_im, w_im))
            self._tiles_done = np.zeros((-(-h_im // _TILE), -(-w_im // _TILE)), dtype=bool)
        u0, v0, w, h = window
        scale = self.scene.camera[self.im_id].depth_scale
        for ty in range(v0 // _TILE, (v0 + h - 1) // _TILE + 1):
            for tx in range(u0 // _TILE, (u0 + w - 1) // _TILE + 1):
                if not self._tiles_done[ty, tx]:
                    a, b = tx * _TILE, ty * _TILE
                    tile = self.depth_raw[b:b + _TILE, a:a + _TILE].astype(np.float64) * scale
                    self._distance[b:b + _TILE, a:a + _TILE] = E.depth_to_distance(tile, self.K, (a, b))
                    self._tiles_done[ty, tx] = True
        return self._distance[v0:v0 + h, u0:u0 + w]

    def gt_render(self, g: int):
        """``render_cropped`` of GT instance ``g`` of this image (made once per process, :class:`ScoringCache`)."""
        gt = self.scene.gt[self.im_id][g]
        return self.cache.gt_render(self.ren_key, self.ren, gt.obj_id, gt.T_co, self.K)

    def gt_distance(self, g: int):
        """:meth:`gt_render` as ``(distance along the ray in mm, window)`` (or None), converted once per image."""
        if g not in self._gt_distance:
            res = self.gt_render(g)
            self._gt_distance[g] = None if res is None else (
                E.depth_to_distance(res[0] * 1000.0, self.K, (res[1][0], res[1][1])), res[1])
        return self._gt_distance[g]

    def error_row(self, m: str, obj_id: int, model: EvalModel, valid_ids: list[int], T_co: np.ndarray) -> np.ndarray:
        """Errors of one estimate ``T_co`` (m) against every valid GT instance of this (image, object), one
        column per threshold of metric ``m``."""
        _, col = self.ths[m]
        gts = self.scene.gt[self.im_id]
        row = metric(m).errors(self, obj_id, model, [mm(gts[g].T_co) for g in valid_ids], valid_ids, T_co)
        return row if col is None else row[:, col]


_COUNT_KEYS = ("evaluated", "beyond_top", "ignored", "submitted", "not_evaluated")
# per (file, object) accumulator fields ahead of the true positives: targets, submitted (of the tally), and the
# evaluated / ignored / beyond_top estimates (of the file's counts)
_TARGETS, _SUBMITTED, _EVALUATED, _IGNORED, _BEYOND = range(5)


@dataclass
class _FileRows:
    """One results file's estimates of the evaluated images, sorted by image and object (file order kept within
    an image's object: the order scoring reads them in), each row as its object, score and pose (18 float64):
    files with the same estimates of an image, or of an (image, object), have the same bytes there, and are
    scored once for it."""

    rows: np.ndarray   # (n, 18): obj_id, score, T_co (16) of the rows, by image and object
    lo: np.ndarray     # rows[lo[i]:hi[i]] are those of images[i]
    hi: np.ndarray
    not_evaluated: int

    @classmethod
    def of(cls, f: EstimateSet, images: np.ndarray) -> _FileRows:
        by_obj = np.argsort(f.obj_id, kind="stable")
        order = by_obj[np.argsort(f.im_id[by_obj], kind="stable")]  # by image, then object, then file order
        rows = np.empty((len(order), 18))
        rows[:, 0] = f.obj_id[order]  # object ids are small integers: exact in float64
        rows[:, 1] = f.score[order]
        rows[:, 2:] = f.T_co[order].reshape(-1, 16)
        im = f.im_id[order]
        lo, hi = np.searchsorted(im, images, "left"), np.searchsorted(im, images, "right")
        return cls(rows, lo, hi, int(len(order) - (hi - lo).sum()))


class _ImageSums:
    """What the estimates of one object in one image (rows of :class:`_FileRows`, file order) add to a results
    file's sums (targets, submitted, evaluated, ignored, beyond_top, true positives per metric and threshold)."""

    def __init__(self, img: ImageEval, models: dict[int, EvalModel], ths: dict, tp_cols: dict[str, slice],
                 n_fields: int, gt_by_obj: dict[int, list[int]], valid: np.ndarray, inst: dict[int, int]) -> None:
        self.img, self.models, self.ths, self.tp_cols, self.n_fields = img, models, ths, tp_cols, n_fields
        self.gt_by_obj, self.valid, self.inst = gt_by_obj, valid, inst
        self._errors: dict[tuple, np.ndarray] = {}  # each estimate's errors once (files share estimates)
        # files often share their evaluated estimates of an (image, object) (a threshold sweep of one tracker
        # run): the matches depend only on those poses in score order, so match each such list once
        self._matches: dict[tuple, dict[str, np.ndarray]] = {}

    def of(self, obj_id: int, seg: np.ndarray) -> np.ndarray:
        gt_ids = self.gt_by_obj.get(obj_id, [])
        valid_ids = [g for g in gt_ids if self.valid[g]]
        v = np.zeros(self.n_fields, dtype=np.int64)
        v[_TARGETS] = len(valid_ids)
        n_top = self.inst.get(obj_id, 0)
        evaluated = top_estimates(seg[:, 1], n_top) if (n_top > 0 and len(seg)) else np.arange(0)
        extra = len(seg) - len(evaluated)
        ignored = min(extra, len(gt_ids) - len(valid_ids))
        v[_SUBMITTED] = len(seg) - ignored
        v[_EVALUATED], v[_IGNORED], v[_BEYOND] = len(evaluated), ignored, extra - ignored
        if not len(evaluated) or not valid_ids:
            return v
        poses = tuple(seg[i, 2:].tobytes() for i in evaluated)
        hits = self._matches.get((obj_id, poses))
        if hits is None:
            hits = {}
            for m, (th, _) in self.ths.items():
                err = []
                for i, pose in zip(evaluated, poses, strict=True):
                    key = (obj_id, m, pose)
                    if key not in self._errors:
                        self._errors[key] = self.img.error_row(m, obj_id, self.models[obj_id], valid_ids,
                                                               seg[i, 2:].reshape(4, 4))
                    err.append(self._errors[key])
                hits[m] = (match_greedy(np.stack(err), th) >= 0).sum(axis=0)
            self._matches[(obj_id, poses)] = hits
        for m, sl in self.tp_cols.items():
            v[sl] = hits[m]
        return v


def evaluate_scene(root: str, scene_id: int, targets: list[Target], files: list[EstimateSet],
                   settings: EvalSettings, cache: ScoringCache | None = None,
                   scene: SceneData | None = None, images: Sequence[int] | None = None) -> list[SceneTally]:
    """Tallies of each results file (``files``, estimates of this scene) for one scene; ``cache``: models,
    renderer and GT renders kept across scenes and calls (default: this process's, :func:`process_cache`);
    ``scene``: the scene's files as already read (default: read here); ``images``: only these images of the
    scene (``files`` then hold the estimates of these images only; the tallies of a scene's parts add up to the
    scene's, every count being an integer)."""
    cache = cache if cache is not None else process_cache()
    ds = EvalDataset(Path(root), settings.split)
    scene = scene if scene is not None else ds.scene(scene_id)
    models = cache.models(ds)
    cam = ds.camera()
    width, height = cam.width, cam.height
    metrics = settings.metrics
    ths = {m: metric_thresholds(m) for m in metrics}
    mspd_scale = 640.0 / width
    inst_by_im: dict[int, dict[int, int]] = {}
    for t in targets:
        inst_by_im.setdefault(t.im_id, {})[t.obj_id] = t.inst_count
    evaluated = sorted(scene.gt) if settings.targets == "all" else sorted(i for i in inst_by_im if i in scene.gt)
    if images is not None:
        part = {int(i) for i in images}
        evaluated = [i for i in evaluated if i in part]
    images = evaluated
    ren_key, ren = cache.renderer(ds, width, height) if any(metric(m).needs_depth for m in metrics) else ((), None)

    n_files = len(files)
    image_arr = np.asarray(images, dtype=np.int64)
    frows = [_FileRows.of(f, image_arr) for f in files]
    n_rows = np.array([fr.hi - fr.lo for fr in frows]).reshape(n_files, len(images))
    objects = sorted({int(o) for f in files for o in np.unique(f.obj_id)} | {t.obj_id for t in targets})
    obj_k = {o: k for k, o in enumerate(objects)}
    tp_cols: dict[str, slice] = {}
    n_fields = _BEYOND + 1
    for m in metrics:
        tp_cols[m] = slice(n_fields, n_fields + len(ths[m][0]))
        n_fields = tp_cols[m].stop
    # integer sums per (file, object), and the image where each (file, object) was first met: the tallies are made
    # in that order, objects of one image in id order, as scoring file by file makes them
    acc = np.zeros((n_files, len(objects), n_fields), dtype=np.int64)
    never = len(images)
    first = np.full((n_files, len(objects)), never, dtype=np.int64)

    for ii, im_id in enumerate(images):
        gts = scene.gt[im_id]
        visib = [i.visib_fract for i in scene.gt_info[im_id]]
        gt_objs = [g.obj_id for g in gts]
        inst = inst_by_im.get(im_id, {})
        valid = valid_gt_mask(gt_objs, visib, inst)
        gt_by_obj: dict[int, list[int]] = {}
        for g, o in enumerate(gt_objs):
            gt_by_obj.setdefault(o, []).append(g)
        K = scene.camera[im_id].K
        img = ImageEval(ds, scene, scene_id, im_id, K, ren, settings, ths, mspd_scale, cache=cache, ren_key=ren_key)
        objs_with_targets = {o for o in inst if any(valid[g] for g in gt_by_obj.get(o, ()))}
        sums = _ImageSums(img, models, ths, tp_cols, n_fields, gt_by_obj, valid, inst)
        # the files with the same estimates of this image (byte for byte, in _FileRows' order) are scored once
        groups: dict[bytes, list[int]] = {}
        if not n_rows[:, ii].all():
            groups[b""] = np.flatnonzero(n_rows[:, ii] == 0).tolist()
        for fi in np.flatnonzero(n_rows[:, ii]).tolist():
            fr = frows[fi]
            groups.setdefault(fr.rows[fr.lo[ii]:fr.hi[ii]].tobytes(), []).append(fi)
        member = np.empty(n_files, dtype=np.int64)
        deltas = []
        seen: dict[tuple[int, bytes], np.ndarray] = {}  # (object, its rows' bytes) -> the sums it adds
        for gi, (key, fis) in enumerate(groups.items()):
            member[fis] = gi
            fr = frows[fis[0]]
            rows = fr.rows[fr.lo[ii]:fr.hi[ii]]
            bounds = [0, *(np.flatnonzero(np.diff(rows[:, 0])) + 1).tolist(), len(rows)]
            segs = {int(rows[a, 0]): (a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)} if key else {}
            d = {}
            for obj_id in sorted(segs.keys() | objs_with_targets):
                a, b = segs.get(obj_id, (0, 0))
                seg = rows[a:b]
                skey = (obj_id, seg.tobytes())
                if skey not in seen:
                    seen[skey] = sums.of(obj_id, seg)
                d[obj_id] = seen[skey]
            deltas.append(d)
        touched = sorted({o for d in deltas for o in d})
        if not touched:
            continue
        ks = np.array([obj_k[o] for o in touched])
        table = np.zeros((len(deltas), len(touched), n_fields), dtype=np.int64)
        met = np.zeros((len(deltas), len(touched)), dtype=bool)
        for gi, d in enumerate(deltas):
            for j, o in enumerate(touched):
                if o in d:
                    table[gi, j] = d[o]
                    met[gi, j] = True
        acc[:, ks, :] += table[member]
        sub = first[:, ks]
        sub[met[member] & (sub == never)] = ii
        first[:, ks] = sub

    out = []
    for fi in range(n_files):
        order = sorted((int(first[fi, k]), o) for o, k in obj_k.items() if first[fi, k] < never)
        tallies = {o: Tally(int(acc[fi, obj_k[o], _TARGETS]), int(acc[fi, obj_k[o], _SUBMITTED]),
                            {m: acc[fi, obj_k[o], sl].copy() for m, sl in tp_cols.items()}) for _, o in order}
        tot = acc[fi].sum(axis=0)
        counts = dict(zip(_COUNT_KEYS, (int(tot[_EVALUATED]), int(tot[_BEYOND]), int(tot[_IGNORED]),
                                        int(tot[_SUBMITTED]), frows[fi].not_evaluated), strict=True))
        out.append(SceneTally(tallies, counts))
    return out


# One thread per worker, and llvmpipe rasterising in the thread that draws (LP_NUM_THREADS=0) rather than handing
# each small depth crop to one rasteriser thread and waiting for it: the same pixels (tests/poseeval compare the
# tallies; the JSON of a 10-scene run is byte-identical), ~10 % less CPU per crop (BENCHMARKS.md).
_WORKER_ENV = {**thread_env(1), "LP_NUM_THREADS": "0"}


def _scene_job(args):
    root, scene_id, targets, files, settings, scene, images = args
    return evaluate_scene(root, scene_id, targets, files, settings, scene=scene, images=images)


def _image_parts(image_ids: Sequence[int], n_scenes: int, workers: int) -> list[list[int]]:
    """A scene's images in contiguous parts, so that a pass has about four tasks per worker: one scene per task
    leaves a worker idle through the last scenes when there are few (the three tuning scenes on two workers)."""
    ims = sorted(int(i) for i in image_ids)
    n = 1 if workers <= 1 else max(1, min(len(ims), -(-4 * workers // max(n_scenes, 1))))
    return [ims[k * len(ims) // n:(k + 1) * len(ims) // n] for k in range(n)]


# ----------------------------------------------------------------------------------------------------------
# Whole-dataset evaluation


def _targets_with_models(targets: dict[int, list[Target]], known_objects: set[int],
                         models_info: Path) -> tuple[dict[int, list[Target]], int]:
    """The targets whose object has a model. GT instances of an object missing from models_info.json cannot be
    matched by any estimate (its rows are refused as unknown), so counting them would only lower recall; they
    are left out with one warning naming the objects and the number of targets dropped (returned too)."""
    dropped: dict[int, int] = {}
    out = {}
    for sid, ts in targets.items():
        out[sid] = [t for t in ts if t.obj_id in known_objects]
        for t in ts:
            if t.obj_id not in known_objects:
                dropped[t.obj_id] = dropped.get(t.obj_id, 0) + t.inst_count
    if dropped:
        log.warning("%s: no model for obj_id %s: %d GT target instance(s) of them left out of the evaluation",
                    models_info, ", ".join(map(str, sorted(dropped))), sum(dropped.values()))
    return out, sum(dropped.values())


def evaluate(dataset_root: Path, results: Sequence[Path | tuple[str, Sequence[Estimate]]],
             settings: EvalSettings = EvalSettings(), progress=None, engine: Engine | None = None) -> list[FileResult]:
    """Score results against a BOP dataset. ``results``: CSV paths, or ``(name, estimates)`` pairs. Scenes are
    scored by ``engine`` (default: ``settings.workers`` local processes; the scores do not depend on it).

    Raises DatasetError when the dataset lacks files, BopFormatError for a bad results file (or, with
    ``settings.strict``, a bad row). ``progress(done, total)`` is called after each scene.
    """
    ds = EvalDataset(Path(dataset_root), settings.split)
    need_depth = any(metric(m).needs_depth for m in settings.metrics)
    scene_ids = ds.check(list(settings.scene_ids) if settings.scene_ids is not None else None,
                         need_depth=need_depth, need_targets=settings.targets == "bop19")
    known_images = {s: ds.image_ids(s) for s in ds.layout.scene_ids()}
    known_objects = set(ds.models_info())
    loaded = []
    for r in results:
        if isinstance(r, tuple):
            name, ests = r
            problems: list[tuple[int, str]] = []
            n_rows = len(ests)
            ests = [e for e in ests if e.scene_id in known_images and e.im_id in known_images[e.scene_id]
                    and e.obj_id in known_objects]
            if len(ests) != n_rows:
                problems.append((0, f"{n_rows - len(ests)} estimates with unknown scene/image/object ids"))
            loaded.append((name, "", ests, problems, n_rows))
        else:
            path = Path(r)
            ests, problems = load_results(path, known_images, known_objects, settings.strict)
            name = path.stem.split("_")[0] if "_" in path.stem else path.stem
            loaded.append((name, str(path), ests, problems, len(ests) + len(problems)))
    targets, no_model = _targets_with_models(ds.targets(settings.targets, scene_ids, settings.visib_min), known_objects,
                                   ds.models_root / "models_info.json")
    scene_set = set(scene_ids)
    engine = engine if engine is not None else LocalEngine(settings.workers)
    by_scene: list[dict[int, list[Estimate]]] = []
    for _, _, ests, _, _ in loaded:
        d: dict[int, list[Estimate]] = {}
        for e in ests:
            d.setdefault(e.scene_id, []).append(e)
        by_scene.append(d)
    jobs = []
    for sid in scene_ids:
        scene = ds.scene(sid)  # parsed once, here (the targets read it too): unpickling costs a quarter of parsing
        for part in _image_parts(known_images[sid], len(scene_ids), engine.workers):
            ims = set(part)
            sets = [EstimateSet.from_estimates([e for e in d.get(sid, ()) if e.im_id in ims]) for d in by_scene]
            jobs.append((str(ds.root), sid, targets[sid], sets, settings, scene, part))
    engine.check_shared(ds.root, read_only=True)
    parts_left = {sid: sum(1 for j in jobs if j[1] == sid) for sid in scene_ids}
    finished = 0

    def done(i: int, _result) -> None:
        nonlocal finished
        parts_left[jobs[i][1]] -= 1
        if parts_left[jobs[i][1]] == 0:
            finished += 1
            if progress:
                progress(finished, len(scene_ids))

    if need_depth and isinstance(engine, LocalEngine):
        # chosen once here: this machine's workers inherit it (MUJOCO_GL) instead of each probing (~0.3 s CPU);
        # a cluster's nodes choose their own
        ensure_backend()
    # a part of a scene per task; a worker keeps its models, depth renderer and GT renders for its next tasks and
    # calls
    part_out = engine.map(_scene_job, jobs, env=_WORKER_ENV,
                          label=lambda job: f"scene {job[1]}" + (f" images {job[6][0]}-{job[6][-1]}" if job[6] else ""),
                          on_done=done)
    scene_out = []
    for sid in scene_ids:  # the parts of a scene in image order: its tallies as one pass would have made them
        merged = [SceneTally({}, {}) for _ in loaded]
        for job, st in zip(jobs, part_out, strict=True):
            if job[1] != sid:
                continue
            for fi, part in enumerate(st):
                for o, t in part.tallies.items():
                    if o in merged[fi].tallies:
                        merged[fi].tallies[o].add(t)
                    else:
                        merged[fi].tallies[o] = t
                for k, v in part.counts.items():
                    merged[fi].counts[k] = merged[fi].counts.get(k, 0) + v
        scene_out.append(merged)
    results_out = []
    for fi, (name, path, ests, problems, n_rows) in enumerate(loaded):
        tallies: dict[tuple[int, int], Tally] = {}
        counts = {"rows": n_rows, "skipped": len(problems),
                  "outside_scenes": sum(1 for e in ests if e.scene_id not in scene_set),
                  "targets_without_model": no_model}
        for sid, st in zip(scene_ids, scene_out, strict=True):
            for o, t in st[fi].tallies.items():
                tallies[(sid, o)] = t
            for k, v in st[fi].counts.items():
                counts[k] = counts.get(k, 0) + v
        results_out.append(FileResult(name, path, tuple(settings.metrics), tallies, counts, problems))
    return results_out


def credit_bounds(dataset_root: Path, estimates: Sequence[Estimate], settings: EvalSettings = EvalSettings()
                  ) -> tuple[list[tuple[tuple[int, int, int], int, float]], int]:
    """An upper bound of the credit each estimate can get in any results file that holds it: the share of the
    metrics' (metric, threshold) pairs at which it is correct against at least one valid GT instance of its object
    in its image (its credit in a file is the share at which matching gives it one; recall is the sum of credits
    over the targets, precision over the submitted estimates). Returns, per estimate of ``settings.scene_ids``
    (all scenes when None) in the given order, ``((scene, image, object), valid GT instances of that object
    there, bound)``, and the number of targets. In this process (no workers); the errors are the evaluator's."""
    ds = EvalDataset(Path(dataset_root), settings.split)
    need_depth = any(metric(m).needs_depth for m in settings.metrics)
    scene_ids = ds.check(list(settings.scene_ids) if settings.scene_ids is not None else None,
                         need_depth=need_depth, need_targets=settings.targets == "bop19")
    cache = process_cache()
    models = cache.models(ds)
    cam = ds.camera()
    ren_key, ren = cache.renderer(ds, cam.width, cam.height) if need_depth else ((), None)
    ths = {m: metric_thresholds(m) for m in settings.metrics}
    targets = ds.targets(settings.targets, scene_ids, settings.visib_min)
    by_image: dict[tuple[int, int], list[int]] = {}
    for i, e in enumerate(estimates):
        by_image.setdefault((e.scene_id, e.im_id), []).append(i)
    out: list = [None] * len(estimates)
    for sid in scene_ids:
        scene = ds.scene(sid)
        inst_by_im: dict[int, dict[int, int]] = {}
        for t in targets[sid]:
            inst_by_im.setdefault(t.im_id, {})[t.obj_id] = t.inst_count
        for im_id in sorted(scene.gt):
            idx = by_image.get((sid, im_id), [])
            if not idx:
                continue
            gt_objs = [g.obj_id for g in scene.gt[im_id]]
            valid = valid_gt_mask(gt_objs, [i.visib_fract for i in scene.gt_info[im_id]], inst_by_im.get(im_id, {}))
            img = ImageEval(ds, scene, sid, im_id, scene.camera[im_id].K, ren, settings, ths, 640.0 / cam.width,
                            cache=cache, ren_key=ren_key)
            for i in idx:
                e = estimates[i]
                ids = [g for g, o in enumerate(gt_objs) if o == e.obj_id and valid[g]]
                bound = 0.0
                if ids and e.obj_id in models:
                    shares = []
                    for m, (th, _) in ths.items():
                        err = img.error_row(m, e.obj_id, models[e.obj_id], ids, np.asarray(e.T_co, dtype=float))
                        err = err[:, None] if err.ndim == 1 else err
                        shares.append(float((err < th[None, :]).any(axis=0).mean()))
                    bound = float(np.mean(shares))
                out[i] = ((sid, im_id, e.obj_id), len(ids), bound)
    n_targets = sum(t.inst_count for sid in scene_ids for t in targets[sid])
    return [b for b in out if b is not None], n_targets
