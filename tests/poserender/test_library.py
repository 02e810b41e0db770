"""The model library: BOP model folders (binary or ASCII PLY, textures or vertex colours) and the bundled assets."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from poserender import library
from poserender.library import default_models_dir, load_models


def test_load_models_reads_a_vertex_coloured_ascii_folder(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(40.0, 20.0, 10.0))  # mm
    colors = np.tile(np.array([[200, 100, 50, 255]], dtype=np.uint8), (len(box.vertices), 1))
    colors[0, :3] = (0, 0, 0)
    box.visual = trimesh.visual.ColorVisuals(box, vertex_colors=colors)
    (tmp_path / "obj_000005.ply").write_bytes(box.export(file_type="ply", encoding="ascii"))
    assert b"format ascii" in (tmp_path / "obj_000005.ply").read_bytes()[:100]
    info = {
        "5": {
            "diameter": 46.0,
            "min_x": -20.0,
            "min_y": -10.0,
            "min_z": -5.0,
            "size_x": 40.0,
            "size_y": 20.0,
            "size_z": 10.0,
        }
    }
    (tmp_path / "models_info.json").write_text(json.dumps(info))
    m = load_models(tmp_path, names={5: "brick"})[5]
    assert m.name == "brick" and m.texture is None and m.uv is None
    assert np.allclose(m.vertices, np.asarray(box.vertices) / 1000.0) and np.array_equal(m.faces, box.faces)
    expected = colors[:, :3].mean(axis=0) / 255.0
    assert np.allclose(m.rgba[:3], expected) and m.rgba[3] == 1.0
    assert math.isclose(m.diameter, 0.046)
    assert library.model_ids(tmp_path) == [5]


def test_load_models_handles_per_face_texcoords_and_plain_meshes(tmp_path: Path) -> None:
    verts = ["0 0 0", "10 0 0", "0 10 0", "0 0 10"]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    tc = [[0, 0, 0, 1, 1, 0], [0, 0, 1, 0, 1, 1], [0, 0, 0.5, 0.5, 1, 1], [1, 0, 0, 1, 1, 1]]
    header = [
        "ply",
        "format ascii 1.0",
        "comment TextureFile tex.png",
        "element vertex 4",
        "property float x",
        "property float y",
        "property float z",
        "element face 4",
        "property list uchar int vertex_indices",
        "property list uchar float texcoord",
        "end_header",
    ]
    body = [
        f"3 {a} {b} {c} 6 " + " ".join(str(t) for t in uv) for (a, b, c), uv in zip(faces, tc, strict=True)
    ]
    (tmp_path / "obj_000001.ply").write_text("\n".join(header + verts + body) + "\n")
    (tmp_path / "obj_000002.ply").write_text(
        "\n".join(
            [h for h in header if "texcoord" not in h and "TextureFile" not in h]
            + verts
            + [f"3 {a} {b} {c}" for a, b, c in faces]
        )
        + "\n"
    )
    from PIL import Image

    Image.fromarray(np.full((4, 4, 3), 90, np.uint8)).save(tmp_path / "tex.png")
    (tmp_path / "models_info.json").write_text(json.dumps({"1": {"diameter": 14.142}, "2": {}}))
    ms = load_models(tmp_path)
    m = ms[1]
    assert m.uv is not None and len(m.uv) == len(m.vertices) and m.texture is not None
    corners = m.vertices[m.faces] * 1000.0  # every face corner keeps its position and its own uv
    src = np.array([[float(t) for t in verts[i].split()] for f in faces for i in f]).reshape(4, 3, 3)
    assert np.allclose(corners, src)
    assert np.allclose(m.uv[m.faces].reshape(4, 6), tc)
    assert np.allclose(m.rgba[:3], 90 / 255.0)
    plain = ms[2]
    assert plain.uv is None and plain.texture is None and plain.rgba == library.DEFAULT_RGBA
    assert math.isclose(plain.diameter, math.sqrt(200) / 1000.0)  # computed: not in models_info.json


def test_load_models_errors_name_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(ValueError, match="nope.*not found"):
        load_models(missing)
    with pytest.raises(ValueError, match="models_info.json"):
        load_models(tmp_path)
    (tmp_path / "models_info.json").write_text(json.dumps({"1": {"diameter": 1.0}}))
    with pytest.raises(ValueError, match="obj_000001.ply"):
        load_models(tmp_path)
    (tmp_path / "obj_000001.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n")
    with pytest.raises(ValueError, match="obj_000001.ply"):
        load_models(tmp_path)


def test_default_models_dir_is_the_checkouts_top_level_assets() -> None:
    import poserender

    d = default_models_dir()
    assert d == Path(poserender.__file__).resolve().parents[1] / "assets" / "hope" / "models"
    assert (d / "models_info.json").is_file()
    assert library.default_assets_dir() == d.parent
