"""A user's own meshes (OBJ, PLY, STL, ... through trimesh) as object models, and their BOP model files."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from posebop.models import ModelInfo, model_path, read_models_info, write_models_info, write_ply
from posecore.geometry import diameter
from poserender.library import ObjectModel
from synth.config import UserMeshConfig


def load_user_mesh(cfg: UserMeshConfig) -> ObjectModel:
    """Load, scale to metres and re-centre on the bounding-box centre (the BOP model frame convention).

    Texture coordinates and a texture image are kept when the file has them (e.g. OBJ + MTL); otherwise the
    mesh's face or vertex colour, or ``cfg.rgba``, is used. ValueError names the file on failure.
    """
    import trimesh

    path = Path(cfg.path)
    if not path.is_file():
        raise ValueError(f"{path}: user mesh not found (scene.objects.meshes, obj_id {cfg.obj_id})")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types on broken files
        raise ValueError(f"{path}: cannot read mesh ({exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path}: holds no triangle mesh")
    V = np.asarray(mesh.vertices, dtype=np.float64) * cfg.scale
    V = V - 0.5 * (V.min(axis=0) + V.max(axis=0))
    uv = texture = None
    rgba = tuple(float(c) for c in cfg.rgba)
    visual = mesh.visual
    if getattr(visual, "kind", None) == "texture" and getattr(visual, "uv", None) is not None:
        image = getattr(getattr(visual, "material", None), "image", None)
        if image is not None:
            uv = np.asarray(visual.uv, dtype=np.float64)
            texture = np.asarray(image.convert("RGB"), dtype=np.uint8)
    elif getattr(visual, "kind", None) in ("vertex", "face"):
        colors = np.asarray(visual.vertex_colors if visual.kind == "vertex" else visual.face_colors, float)
        rgba = tuple(float(c) for c in colors[:, :4].mean(axis=0) / 255.0)
    # the file's own vertex normals when it has them, else trimesh's (face normals averaged at each vertex);
    # the model PLY carries them, and renderers that shade with PLY normals (bop_toolkit's) need them
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    return ObjectModel(obj_id=cfg.obj_id, name=cfg.name or path.stem, vertices=V,
                       faces=np.asarray(mesh.faces, dtype=np.int64), uv=uv, texture=texture, rgba=rgba,
                       diameter=diameter(V), normals=normals, source=path)


def add_models_to_folder(models_dir: Path, models: Sequence[ObjectModel]) -> None:
    """Write user models into a BOP ``models/`` folder (PLY in mm + texture) and add them to every
    ``models_info*.json`` there (no symmetries)."""
    from PIL import Image

    for m in models:
        tex_name = None
        if m.texture is not None:
            tex_name = f"obj_{m.obj_id:06d}.png"
            Image.fromarray(m.texture).save(models_dir / tex_name)
        write_ply(model_path(models_dir, m.obj_id), m.vertices, m.faces, normals=m.normals, uv=m.uv,
                  texture_file=tex_name)
    for info_path in sorted(models_dir.glob("models_info*.json")):
        infos = read_models_info(info_path)
        for m in models:
            lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
            infos[m.obj_id] = ModelInfo(m.obj_id, m.diameter, lo, hi - lo)
        write_models_info(info_path, infos)
