"""Object models for rendering: load a BOP ``models/`` folder (PLY in mm) into metres.

Works with the bundled HOPE stand-ins (``assets/hope/models``, see ``synth/objects/build.py``) and with any real BOP
models folder, e.g. the official HOPE models: ascii or binary PLY with per-vertex texture coordinates and a
``comment TextureFile`` header line, per-face ``texcoord`` lists, per-vertex colours, or no colour at all.
Vertices keep their file order (PLY parsed by trimesh without processing; nothing is merged).
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.models import model_path, read_ply
from posecore.geometry import diameter
from posecore.resources import package_path
from poserender.catalog import HOPE_OBJECTS

DEFAULT_RGBA: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
_PLY_NAME = re.compile(r"^obj_(\d{6})\.ply$")


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """A renderable object model in the BOP model frame (metres).

    vertices (N, 3) m; faces (M, 3) int64 vertex indices; uv (N, 2) per-vertex texture coordinates with
    v up (v = 0 is the bottom image row) or None; texture (H, W, 3) uint8 with row 0 at the top, or None;
    rgba: fallback colour in [0, 1] (mean texture or vertex colour); diameter (m, from models_info.json);
    normals (N, 3) unit vertex normals if the file had them; colors (N, 3) uint8 vertex colours if any.
    """

    obj_id: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    texture: np.ndarray | None
    rgba: tuple[float, float, float, float]
    diameter: float
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    source: Path | None = field(default=None)


def default_assets_dir() -> Path:
    """The bundled HOPE stand-ins (``synth build-assets`` writes them): the checkout's top-level ``assets/hope``,
    which the wheel maps into this package at build time (``poserender/assets/hope``, found through
    ``importlib.resources``)."""
    installed = package_path("poserender", "assets", "hope")
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parent.parent / "assets" / "hope"  # a checkout (or an editable install)


def default_models_dir() -> Path:
    """The BOP models folder of the bundled HOPE stand-ins (``assets/hope/models``)."""
    return default_assets_dir() / "models"


def _models_dir(models_dir: Path | str | None) -> Path:
    d = Path(models_dir) if models_dir is not None else default_models_dir()
    if not d.is_dir():
        hint = " (generate it with `synth build-assets`)" if models_dir is None else ""
        raise ValueError(f"{d}: BOP models folder not found{hint}")
    return d


def read_models_info_mm(models_dir: Path | str | None = None) -> dict[int, dict]:
    """The raw ``models_info.json`` of a models folder (values in mm), keyed by integer obj_id."""
    d = _models_dir(models_dir)
    path = d / "models_info.json"
    if not path.is_file():
        raise ValueError(f"{path}: models_info.json not found in the BOP models folder")
    try:
        data = json.loads(path.read_text())
        return {int(k): dict(v) for k, v in data.items()}
    except (ValueError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: cannot read models_info.json ({exc})") from exc


def _read_texture(path: Path) -> np.ndarray:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"), dtype=np.uint8).copy()
    except Exception as exc:
        raise ValueError(f"{path}: cannot read the texture image ({exc})") from exc


def load_models(
    models_dir: Path | str | None = None,
    obj_ids: Iterable[int] | None = None,
    names: Mapping[int, str] | None = None,
) -> dict[int, ObjectModel]:
    """Load the models of a BOP models folder (default: the bundled HOPE stand-ins), in metres.

    ``obj_ids`` selects models (default: every id in ``models_info.json``). ``names`` maps ids to names;
    by default the HOPE names are used for ids 1..28 and ``obj_{id:06d}`` otherwise. A model's diameter
    comes from ``models_info.json`` (mm -> m) or, when missing there, from its vertices. Raises ValueError
    naming the path for a missing folder, a missing ``models_info.json``, a missing or unreadable PLY.
    A missing texture image degrades to the fallback colour (``texture`` None, ``uv`` kept).
    """
    d = _models_dir(models_dir)
    info = read_models_info_mm(d)
    ids = sorted(info) if obj_ids is None else [int(i) for i in obj_ids]
    hope_names = {o.obj_id: o.name for o in HOPE_OBJECTS}
    out: dict[int, ObjectModel] = {}
    for obj_id in ids:
        path = model_path(d, obj_id)
        if obj_id not in info and not path.is_file():
            raise ValueError(f"{d}: object {obj_id} is neither in models_info.json nor a PLY file")
        mesh = read_ply(path)
        texture = None
        tex_file = mesh.texture_file
        if tex_file is not None and Path(tex_file).is_file() and mesh.uv is not None:
            texture = _read_texture(Path(tex_file))
        if texture is not None:
            rgba = tuple(float(v) for v in texture.reshape(-1, 3).mean(axis=0) / 255.0) + (1.0,)
        elif mesh.colors is not None:
            rgba = tuple(float(v) for v in mesh.colors.mean(axis=0) / 255.0) + (1.0,)
        else:
            rgba = DEFAULT_RGBA
        entry = info.get(obj_id, {})
        diam = float(entry["diameter"]) / 1000.0 if "diameter" in entry else diameter(mesh.vertices)
        if names is not None and obj_id in names:
            name = names[obj_id]
        else:
            name = hope_names.get(obj_id, f"obj_{obj_id:06d}")
        out[obj_id] = ObjectModel(
            obj_id=obj_id,
            name=name,
            vertices=mesh.vertices,
            faces=mesh.faces,
            uv=mesh.uv,
            texture=texture,
            rgba=rgba,
            diameter=diam,
            normals=mesh.normals,
            colors=mesh.colors,
            source=path,
        )
    return out


def model_ids(models_dir: Path | str | None = None) -> list[int]:
    """Object ids with a PLY file in a models folder (``obj_{id:06d}.ply``), sorted."""
    d = _models_dir(models_dir)
    return sorted(int(m.group(1)) for p in d.iterdir() if (m := _PLY_NAME.match(p.name)))
