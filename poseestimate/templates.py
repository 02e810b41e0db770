"""Template sets of the RGB method: for every model of a BOP models folder, SIFT features of views rendered by the
project's renderer at known poses, each with the model point it sees (metres, model frame).

A template set is built once per model set and cached as one ``.npz``: a fingerprint (SHA-256 of the models' PLY
and texture files, the settings and the format version) says which models and settings it was built for, so a
cache of other models or other settings is detected, never silently used. The default cache folder is
``$XDG_CACHE_HOME/temporal-pose/templates`` (``~/.cache/...``), one file per fingerprint; never inside the package.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.models import model_path, read_ply
from posecore.engine import NO_PROGRESS, Engine, LocalEngine, Progress, thread_env
from posecore.errors import UserError
from posecore.geometry import invert

TEMPLATE_FORMAT = "poseestimate-templates"
TEMPLATE_VERSION = 1
# The template camera (the paper's RealSense D415 at 640 x 480): templates depend on the models only, not on a
# dataset's camera (PnP takes the frame's own K).
TEMPLATE_K = np.array([[614.193, 0.0, 326.268], [0.0, 614.193, 238.851], [0.0, 0.0, 1.0]])
TEMPLATE_SIZE = (640, 480)
# What numpy raises on a file that is not a whole .npz: truncated (no zip directory), corrupt (bad CRC or
# deflate stream), not a zip, a missing member or an unreadable one
_UNREADABLE = (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)


@dataclass(frozen=True)
class TemplateSettings:
    """How template views are made: ``views`` directions on a Fibonacci sphere around each object, at the distance
    where the object's diameter spans ``span_px`` pixels (clipped to ``distance_m``), at most ``features`` SIFT
    features per view (OpenCV's ``contrast`` threshold)."""

    views: int = 160
    span_px: float = 180.0
    distance_m: tuple[float, float] = (0.25, 0.8)
    features: int = 250
    contrast: float = 0.02

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> TemplateSettings:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclass(frozen=True)
class TemplateSet:
    """All template features: ``desc`` (N, 128) uint8 SIFT descriptors, ``pts`` (N, 3) float32 model points (m),
    ``obj`` (N,) int32 object id, ``view`` (N,) int32 view index; ``T_co`` (n_obj, views, 4, 4) the template
    poses of ``obj_ids``; ``fingerprint`` of the models and settings."""

    desc: np.ndarray
    pts: np.ndarray
    obj: np.ndarray
    view: np.ndarray
    obj_ids: np.ndarray
    T_co: np.ndarray
    fingerprint: str
    settings: dict


def texture_file(models_dir: Path, obj_id: int) -> Path | None:
    """The texture image a model's PLY names (``comment TextureFile``), when it exists; None otherwise."""
    tex = read_ply(model_path(models_dir, obj_id)).texture_file
    return Path(tex) if tex is not None and Path(tex).is_file() else None


def model_ids_of(models_dir: Path) -> list[int]:
    """The object ids of a models folder (``models_info.json``); BopFormatError when it is not a models folder."""
    from posebop.models import read_models_info

    info = Path(models_dir) / "models_info.json"
    if not info.is_file():
        raise BopFormatError(f"{models_dir}: not a BOP models folder (no models_info.json)")
    return sorted(read_models_info(info))


def check_textured(models_dir: Path, obj_ids: Sequence[int]) -> dict[int, Path]:
    """Every model's texture file; UserError naming the untextured ones (SIFT needs texture to match)."""
    out, missing = {}, []
    for oid in obj_ids:
        if not model_path(models_dir, oid).is_file():
            raise BopFormatError(f"{model_path(models_dir, oid)}: model PLY not found (listed in models_info.json)")
        tex = texture_file(models_dir, oid)
        if tex is None:
            missing.append(model_path(models_dir, oid).name)
        else:
            out[oid] = tex
    if missing:
        raise UserError(f"{models_dir}: {len(missing)} model(s) without a texture ({', '.join(missing[:5])}"
                        f"{', ...' if len(missing) > 5 else ''}): the RGB method matches image features of the "
                        "models' textures, so every PLY needs a 'comment TextureFile' naming an existing image")
    return out


def fingerprint(models_dir: Path, settings: TemplateSettings) -> str:
    """SHA-256 of the models' PLY and texture bytes (in id order), the settings and the format version."""
    models_dir = Path(models_dir)
    ids = model_ids_of(models_dir)
    textures = check_textured(models_dir, ids)
    h = hashlib.sha256()
    h.update(json.dumps({"format": TEMPLATE_FORMAT, "version": TEMPLATE_VERSION, "settings": settings.to_dict(),
                         "K": TEMPLATE_K.tolist(), "size": TEMPLATE_SIZE}, sort_keys=True).encode())
    for oid in ids:
        h.update(f"obj {oid}".encode())
        h.update(model_path(models_dir, oid).read_bytes())
        h.update(textures[oid].read_bytes())
    return h.hexdigest()


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "temporal-pose" / "templates"


def default_cache_path(fp: str) -> Path:
    return default_cache_dir() / f"sift-{fp[:16]}.npz"


def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (Fibonacci lattice), (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def look_at_T_co(direction: np.ndarray, distance: float) -> np.ndarray:
    """The object pose in an OpenCV camera placed at ``distance * direction`` (model frame) looking at the model
    origin: z forward to the origin, x horizontal (as level as the direction allows)."""
    z = -np.asarray(direction, float) / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T_oc = np.eye(4)
    T_oc[:3, :3] = np.column_stack([x, y, z])
    T_oc[:3, 3] = -z * distance
    return invert(T_oc)


def make_sift(settings_features: int, contrast: float):
    import cv2

    return cv2.SIFT_create(nfeatures=int(settings_features), contrastThreshold=float(contrast))


def crop_to_object(rgb: np.ndarray, depth: np.ndarray, pad: int = 8
                   ) -> tuple[np.ndarray, np.ndarray, tuple[int, int]] | None:
    """The render cropped to the object's box plus ``pad`` pixels (SIFT's cost grows with the image, not the
    object): ``(rgb, depth, (u0, v0))``, or None when the object is not in the image."""
    vs, us = np.nonzero(depth > 0)
    if len(us) == 0:
        return None
    u0, v0 = max(int(us.min()) - pad, 0), max(int(vs.min()) - pad, 0)
    u1, v1 = min(int(us.max()) + pad + 1, depth.shape[1]), min(int(vs.max()) + pad + 1, depth.shape[0])
    return rgb[v0:v1, u0:u1], depth[v0:v1, u0:u1], (u0, v0)


def features_with_points(sift, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, T_co: np.ndarray,
                         offset: tuple[int, int] = (0, 0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SIFT keypoints of a render of one object (RGB + depth), kept where the depth is on the object and smooth
    (a keypoint on the silhouette sees the background half of the time): ``(uv (n, 2) px, desc (n, 128) uint8,
    model points (n, 3) m)``. ``offset``: where the crop ``rgb`` starts in the image ``K`` belongs to."""
    import cv2

    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    obj = depth > 0
    mask = cv2.erode(obj.astype(np.uint8) * 255, np.ones((5, 5), np.uint8))
    kps, desc = sift.detectAndCompute(gray, mask)
    if desc is None or not kps:
        return np.zeros((0, 2)), np.zeros((0, 128), np.uint8), np.zeros((0, 3))
    uv = np.array([k.pt for k in kps], dtype=np.float64)
    ui = np.clip(np.rint(uv[:, 0]).astype(int), 1, depth.shape[1] - 2)
    vi = np.clip(np.rint(uv[:, 1]).astype(int), 1, depth.shape[0] - 2)
    patch = np.stack([depth[vi + dv, ui + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)], axis=1)
    z = depth[vi, ui]
    ok = (patch.min(axis=1) > 0) & (patch.max(axis=1) - patch.min(axis=1) < 0.01)
    uv_img = uv + np.asarray(offset, float)
    # the model point behind each keypoint: depth back-projected, taken into the model frame
    p_c = np.column_stack([(uv_img[:, 0] - K[0, 2]) / K[0, 0] * z, (uv_img[:, 1] - K[1, 2]) / K[1, 1] * z, z])
    p_o = (p_c - T_co[:3, 3]) @ T_co[:3, :3]
    return uv_img[ok], np.clip(desc[ok], 0, 255).astype(np.uint8), p_o[ok]


@dataclass(frozen=True)
class _ModelJob:
    """One model's template views: a task of the build (picklable)."""

    models_dir: Path
    obj_id: int
    settings: TemplateSettings


def _build_model(job: _ModelJob, progress: Progress = NO_PROGRESS
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(desc, pts, view, T_co (views, 4, 4))`` of one model, rendered in a scene of that model alone (the
    same pixels as in a scene of all models: the others are hidden)."""
    from poserender.alone import ModelScene
    from poserender.library import load_models

    s = job.settings
    try:
        model = load_models(job.models_dir, [job.obj_id])[job.obj_id]
    except ValueError as exc:
        raise BopFormatError(str(exc)) from None
    scene = ModelScene({job.obj_id: model}, TEMPLATE_K, *TEMPLATE_SIZE)
    sift = make_sift(s.features, s.contrast)
    lo, hi = s.distance_m
    dist = float(np.clip(TEMPLATE_K[0, 0] * model.diameter / s.span_px, lo, hi))
    desc, pts, view = [np.zeros((0, 128), np.uint8)], [np.zeros((0, 3), np.float32)], [np.zeros(0, np.int32)]
    poses = np.zeros((s.views, 4, 4))
    try:
        for v, d in enumerate(sphere_directions(s.views)):
            T_co = look_at_T_co(d, dist)
            poses[v] = T_co
            crop = crop_to_object(*scene.render(job.obj_id, T_co))
            if crop is None:
                continue
            _, de, p = features_with_points(sift, crop[0], crop[1], TEMPLATE_K, T_co, crop[2])
            desc.append(de)
            pts.append(p.astype(np.float32))
            view.append(np.full(len(de), v, np.int32))
    finally:
        scene.close()
    progress.add(1)
    return np.concatenate(desc), np.concatenate(pts), np.concatenate(view), poses


def build_templates(models_dir: Path, settings: TemplateSettings | None = None,
                    progress: Callable[[int, int], None] | None = None, workers: int = 1,
                    engine: Engine | None = None) -> TemplateSet:
    """Render every model at ``settings.views`` poses and collect their SIFT features with model points: one
    model per task of ``engine`` (default: ``workers`` local processes), the same set whatever runs them."""
    models_dir = Path(models_dir)
    settings = settings or TemplateSettings()
    fp = fingerprint(models_dir, settings)  # also checks the textures
    ids = model_ids_of(models_dir)
    engine = engine if engine is not None else LocalEngine(workers)
    engine.check_shared(models_dir, read_only=True)
    done = [0]

    def model_done(n: int) -> None:
        done[0] += n
        if progress is not None:
            progress(done[0], len(ids))

    parts = engine.map(_build_model, [_ModelJob(models_dir, oid, settings) for oid in ids], env=thread_env(),
                       label=lambda j: f"model {j.obj_id}", on_report=model_done)
    obj = [np.full(len(de), oid, np.int32) for oid, (de, _, _, _) in zip(ids, parts, strict=True)]
    return TemplateSet(np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
                       np.concatenate(obj), np.concatenate([p[2] for p in parts]), np.array(ids, np.int32),
                       np.stack([p[3] for p in parts]), fp, settings.to_dict())


def save_templates(path: Path, ts: TemplateSet) -> None:
    """Write a template set (atomically: a temporary file renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    meta = json.dumps({"format": TEMPLATE_FORMAT, "version": TEMPLATE_VERSION, "fingerprint": ts.fingerprint,
                       "settings": ts.settings})
    np.savez_compressed(tmp, desc=ts.desc, pts=ts.pts, obj=ts.obj, view=ts.view, obj_ids=ts.obj_ids, T_co=ts.T_co,
                        meta=np.array(meta))
    os.replace(tmp, path)


def read_template_meta(path: Path) -> dict:
    """The header of a template set (format, version, fingerprint, settings); UserError when it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
    except _UNREADABLE as exc:
        raise UserError(f"{path}: not a readable template set ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != TEMPLATE_FORMAT or meta.get("version") != TEMPLATE_VERSION:
        got = meta if not isinstance(meta, dict) else f"format {meta.get('format')!r}, version {meta.get('version')!r}"
        raise UserError(f"{path}: not a version-{TEMPLATE_VERSION} {TEMPLATE_FORMAT} file ({got}); rebuild it")
    return meta


def load_templates(path: Path, expected_fingerprint: str | None = None) -> TemplateSet:
    """Read a template set; UserError for an unreadable file, another format, or (with ``expected_fingerprint``)
    a set built for other models or settings."""
    path = Path(path)
    meta = read_template_meta(path)
    if expected_fingerprint is not None and meta["fingerprint"] != expected_fingerprint:
        raise UserError(f"{path}: template set built for other models (fingerprint {meta['fingerprint'][:12]}, "
                        f"these models {expected_fingerprint[:12]}); rebuild it with 'estimate build-templates "
                        "MODELS_DIR --templates PATH --rebuild' or pass --rebuild-templates to 'estimate run'")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in ("desc", "pts", "obj", "view", "obj_ids", "T_co")}
    except _UNREADABLE as exc:
        raise UserError(f"{path}: not a readable template set ({exc})") from None
    return TemplateSet(arrays["desc"], arrays["pts"], arrays["obj"], arrays["view"], arrays["obj_ids"],
                       arrays["T_co"], meta["fingerprint"], meta["settings"])
