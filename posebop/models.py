"""BOP object models: ``models_info.json``, PLY meshes in millimetres, symmetry transformations."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.jsonio import read_json
from posecore.geometry import so3_exp


@dataclass(frozen=True)
class ModelInfo:
    """One entry of ``models_info.json``, converted to metres.

    ``symmetries_discrete``: 4x4 transforms ``T_oo'`` in metres. ``symmetries_continuous``: (axis, offset_m).
    """

    obj_id: int
    diameter: float
    bbox_min: np.ndarray
    bbox_size: np.ndarray
    symmetries_discrete: tuple[np.ndarray, ...] = ()
    symmetries_continuous: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    extra: Mapping = field(default_factory=dict)

    @property
    def bounding_sphere_radius(self) -> float:
        return 0.5 * self.diameter

    def to_json(self) -> dict:
        """The ``models_info.json`` entry (mm): diameter, ``min_*`` / ``size_*``, other fields read with the
        entry, ``symmetries_continuous`` then ``symmetries_discrete`` (the order of the bundled files)."""
        out: dict = {"diameter": self.diameter * 1000.0}
        for axis, lo, size in zip("xyz", self.bbox_min * 1000.0, self.bbox_size * 1000.0, strict=True):
            out[f"min_{axis}"] = float(lo)
            out[f"size_{axis}"] = float(size)
        out.update(self.extra)
        if self.symmetries_continuous:
            out["symmetries_continuous"] = [{"axis": _whole_as_int(np.asarray(a, float)),
                                             "offset": _whole_as_int(np.asarray(o, float) * 1000.0)}
                                            for a, o in self.symmetries_continuous]
        if self.symmetries_discrete:
            syms = []
            for S in self.symmetries_discrete:
                S = np.array(S, dtype=np.float64)
                S[:3, 3] *= 1000.0
                syms.append((S.reshape(16) + 0.0).tolist())  # + 0.0: no -0.0 in the file
            out["symmetries_discrete"] = syms
        return out


def _whole_as_int(values: np.ndarray) -> list:
    """Whole numbers as ints, others as floats: BOP's own files write a continuous symmetry as
    ``{"axis": [0, 0, 1], "offset": [0, 0, 0]}``."""
    return [int(v) if float(v).is_integer() else float(v) for v in values]


def read_models_info(path: Path) -> dict[int, ModelInfo]:
    """Read ``models_info.json`` (mm) into ``ModelInfo`` records (m); missing fields are named."""
    data = read_json(path)
    if not isinstance(data, dict):
        raise BopFormatError(f"{path}: expected an object keyed by obj_id")
    out = {}
    for key, entry in data.items():
        try:
            obj_id = int(key)
            diameter = float(entry["diameter"]) / 1000.0
            lo = np.array([entry[f"min_{a}"] for a in "xyz"], dtype=np.float64) / 1000.0
            size = np.array([entry[f"size_{a}"] for a in "xyz"], dtype=np.float64) / 1000.0
        except (KeyError, TypeError, ValueError) as exc:
            raise BopFormatError(f"{path}: object {key}: missing or malformed field {exc}") from exc
        disc = []
        for sym in entry.get("symmetries_discrete", []):
            S = np.asarray(sym, dtype=np.float64).reshape(4, 4).copy()
            S[:3, 3] /= 1000.0
            disc.append(S)
        cont = [(np.asarray(s["axis"], dtype=np.float64), np.asarray(s["offset"], dtype=np.float64) / 1000.0)
                for s in entry.get("symmetries_continuous", [])]
        extra = {k: v for k, v in entry.items() if not k.startswith(("min_", "size_", "symmetries_", "diameter"))}
        out[obj_id] = ModelInfo(obj_id, diameter, lo, size, tuple(disc), tuple(cont), extra)
    return out


def write_models_info(path: Path, infos: Mapping[int, ModelInfo]) -> None:
    """Write ``models_info.json`` (mm, objects in id order, two-space indented as the bundled models' files),
    atomically. The one writer of the file: datasets, bundled assets and user meshes all go through it."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps({str(k): infos[k].to_json() for k in sorted(infos)}, indent=2) + "\n")
    os.replace(tmp, path)


def symmetry_transformations(info: ModelInfo, max_sym_disc_step: float = 0.01) -> np.ndarray:
    """All symmetry transforms ``S`` (n, 4, 4; metres) of a model, as bop_toolkit builds them.

    Identity plus the discrete ones, each composed with the continuous symmetries discretised into
    ``ceil(pi / max_sym_disc_step)`` rotations (315 for the default step).
    """
    disc = [np.eye(4)] + [np.asarray(S, dtype=np.float64) for S in info.symmetries_discrete]
    cont = []
    for axis, offset in info.symmetries_continuous:
        unit = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        steps = int(math.ceil(math.pi / max_sym_disc_step))
        for i in range(steps):
            R = so3_exp(unit * (i * 2.0 * math.pi / steps))
            S = np.eye(4)
            S[:3, :3] = R
            S[:3, 3] = -R @ offset + offset
            cont.append(S)
    if not cont:
        return np.stack(disc)
    return np.stack([C @ D for D in disc for C in cont])


@dataclass(frozen=True)
class PlyMesh:
    """A model mesh in metres. ``uv`` (N, 2) and ``colors`` (N, 3 uint8) are optional per-vertex data;
    ``texture_file`` is the image named by a ``comment TextureFile`` header line, if any."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    colors: np.ndarray | None = None
    texture_file: Path | None = None


def model_path(models_dir: Path, obj_id: int) -> Path:
    return Path(models_dir) / f"obj_{obj_id:06d}.ply"


def _header(path: Path) -> tuple[list[str], str | None]:
    """The PLY header lines and the ``comment TextureFile`` name, if any."""
    lines: list[str] = []
    texture = None
    with open(path, "rb") as fh:
        first = fh.readline()
        if first.strip() != b"ply":
            raise BopFormatError(f"{path}: not a PLY file")
        for raw in fh:
            line = raw.decode("ascii", errors="replace").strip()
            lines.append(line)
            parts = line.split(None, 2)
            if len(parts) == 3 and parts[0] in ("comment", "obj_info") and parts[1].lower() == "texturefile":
                texture = parts[2].strip()
            if line == "end_header":
                break
        else:
            raise BopFormatError(f"{path}: PLY header has no end_header")
    return lines, texture


def _field(data, name: str) -> np.ndarray | None:
    try:
        return np.asarray(data[name])
    except (KeyError, ValueError, IndexError, TypeError):
        return None


def _unmerge(faces: np.ndarray, texcoord: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-face-corner UVs -> per-vertex UVs: one new vertex per distinct (vertex, u, v) corner.

    Returns (source vertex index per new vertex, new faces, uv per new vertex), in first-seen order.
    """
    corners = np.column_stack([faces.reshape(-1), texcoord.reshape(-1, 2)])
    uniq, first, inv = np.unique(corners, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # keep the file's order of first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return uniq[order, 0].astype(np.int64), rank[inv.reshape(-1)].reshape(faces.shape), uniq[order, 1:]


def read_ply(path: Path | str) -> PlyMesh:
    """Read a BOP model PLY (mm, ascii or binary) into arrays in metres, keeping the vertex order.

    Handles per-vertex UVs (with a ``comment TextureFile`` header line, as the official BOP models have),
    per-face ``texcoord`` lists (split into per-vertex UVs), vertex colours, or none of these.
    Raises BopFormatError (a ValueError) naming the file.
    """
    from trimesh.exchange.ply import load_ply

    path = Path(path)
    if not path.is_file():
        raise BopFormatError(f"{path}: model PLY not found")
    _, tex_name = _header(path)
    try:
        with open(path, "rb") as fh:
            kw = load_ply(fh, skip_materials=True, fix_texture=False)
    except Exception as exc:  # trimesh raises many kinds of errors on broken files
        raise BopFormatError(f"{path}: cannot read PLY ({type(exc).__name__}: {exc})") from exc
    elements = kw.get("metadata", {}).get("_ply_raw", {})
    vdata = elements.get("vertex", {}).get("data") if "vertex" in elements else None
    faces = kw.get("faces")
    if vdata is None or kw.get("vertices") is None or faces is None or len(faces) == 0:
        raise BopFormatError(f"{path}: PLY holds no triangle mesh (vertices and faces)")
    V = np.asarray(kw["vertices"], dtype=np.float64) / 1000.0
    F = np.asarray(faces, dtype=np.int64)
    if F.ndim != 2 or F.shape[1] != 3:
        raise BopFormatError(f"{path}: faces are not triangles (shape {F.shape})")
    if F.min() < 0 or F.max() >= len(V):
        raise BopFormatError(f"{path}: face indices out of range")
    uv = None
    for un, vn in (("texture_u", "texture_v"), ("u", "v"), ("s", "t"), ("texture_s", "texture_t")):
        u, v = _field(vdata, un), _field(vdata, vn)
        if u is not None and v is not None:
            uv = np.column_stack([u, v]).astype(np.float64)
            break
    normals = None
    nx, ny, nz = (_field(vdata, k) for k in ("nx", "ny", "nz"))
    if nx is not None and ny is not None and nz is not None:
        normals = np.column_stack([nx, ny, nz]).astype(np.float64)
    colors = None
    r, g, b = (_field(vdata, k) for k in ("red", "green", "blue"))
    if r is None:
        r, g, b = (_field(vdata, k) for k in ("diffuse_red", "diffuse_green", "diffuse_blue"))
    if r is not None and g is not None and b is not None:
        c = np.column_stack([r, g, b]).astype(np.float64)
        if c.max(initial=0.0) <= 1.0 and np.asarray(r).dtype.kind == "f":
            c = c * 255.0
        colors = np.clip(np.round(c), 0, 255).astype(np.uint8)
    fdata = elements.get("face", {}).get("data") if "face" in elements else None
    texcoord = _field(fdata, "texcoord") if fdata is not None else None
    if uv is None and texcoord is not None:
        tc = np.asarray(texcoord)
        if tc.dtype.names:  # (count, values) records from a binary list property
            tc = np.asarray(tc[tc.dtype.names[-1]])
        tc = np.asarray(tc, dtype=np.float64)
        if tc.shape == (len(F), 6):
            src, F, uv = _unmerge(F, tc)
            V = V[src]
            normals = normals[src] if normals is not None else None
            colors = colors[src] if colors is not None else None
    tex_path = (path.parent / tex_name) if tex_name else None
    return PlyMesh(V, F, normals, uv, colors, tex_path)


def ply_bytes(
    vertices_mm: np.ndarray,
    normals: np.ndarray,
    uv: np.ndarray | None,
    faces: np.ndarray,
    texture_file: str | None = None,
) -> bytes:
    """A BOP-style binary little-endian PLY (float32 vertex properties, ``uchar int`` face lists)."""
    n, m = len(vertices_mm), len(faces)
    props = ["x", "y", "z", "nx", "ny", "nz"] + (["texture_u", "texture_v"] if uv is not None else [])
    header = ["ply", "format binary_little_endian 1.0"]
    if texture_file:
        header.append(f"comment TextureFile {texture_file}")
    header.append(f"element vertex {n}")
    header += [f"property float {p}" for p in props]
    header += [f"element face {m}", "property list uchar int vertex_indices", "end_header"]
    cols = [vertices_mm, normals] + ([uv] if uv is not None else [])
    vdata = np.ascontiguousarray(np.concatenate(cols, axis=1), dtype="<f4")
    fdata = np.zeros(m, dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    fdata["n"] = 3
    fdata["idx"] = faces
    return ("\n".join(header) + "\n").encode("ascii") + vdata.tobytes() + fdata.tobytes()


def write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None,
              uv: np.ndarray | None = None, texture_file: str | None = None) -> None:
    """Write a model PLY from metres (stored in millimetres, as BOP models are)."""
    if normals is None:
        normals = np.zeros_like(np.asarray(vertices, dtype=np.float64))
    Path(path).write_bytes(ply_bytes(np.asarray(vertices, dtype=np.float64) * 1000.0, normals, uv, faces,
                                     texture_file))
