"""HOPE stand-ins as the generator builds them: meshes, textures, the asset builder and the models it writes."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from poserender import catalog
from poserender.catalog import HOPE_OBJECTS, by_id, by_name
from poserender.library import ObjectModel, default_models_dir, load_models
from synth.objects import build, shapes, textures


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh build of all 28 objects in a temporary folder."""
    out = tmp_path_factory.mktemp("hope_a")
    build.build_assets(out)
    return out


@pytest.fixture(scope="module")
def models(built: Path) -> dict[int, ObjectModel]:
    return load_models(built / "models")


def test_rest_heights_match_the_meshes() -> None:
    """The catalog's rest height of each rest rotation is the generated mesh's depth below its centre."""
    for obj in HOPE_OBJECTS:
        for R in obj.rest_rotations():
            V = shapes.build_mesh(obj)[0] @ R.T
            assert math.isclose(-V[:, 2].min(), obj.rest_height(R), abs_tol=1e-9)


@pytest.mark.parametrize("obj", HOPE_OBJECTS, ids=lambda o: o.name)
def test_mesh_bbox_equals_catalog_size_and_mesh_is_closed(obj: catalog.HopeObject) -> None:
    V, F, UV = shapes.build_mesh(obj)
    assert V.dtype == np.float64 and V.shape[1] == 3 and F.shape[1] == 3 and UV.shape == (len(V), 2)
    assert 200 <= len(V) <= 3000
    assert np.allclose(V.max(axis=0) - V.min(axis=0), obj.size, atol=1e-6, rtol=0)
    assert np.allclose(V.max(axis=0) + V.min(axis=0), 0.0, atol=1e-9)
    assert UV.min() >= 0.0 and UV.max() <= 1.0
    assert F.min() == 0 and F.max() == len(V) - 1
    merged = trimesh.Trimesh(V, F, process=False)
    merged.merge_vertices(merge_tex=True, merge_norm=True)
    assert merged.is_watertight and merged.is_winding_consistent
    assert merged.volume > 0.3 * np.prod(obj.size)  # outward normals, plausible fill of the bbox
    N = shapes.vertex_normals(V, F)
    assert np.allclose(np.linalg.norm(N, axis=1), 1.0)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (np.einsum("ij,ij->i", fn, N[F].sum(axis=1)) > 0).all()  # vertex normals agree with the winding


def test_meshes_and_textures_are_deterministic() -> None:
    for obj in (by_name("Cookies"), by_name("Ketchup"), by_name("Milk")):
        a, b = shapes.build_mesh(obj), shapes.build_mesh(obj)
        assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
        ta, tb = textures.make_texture(obj), textures.make_texture(obj)
        assert ta.shape == (512, 512, 3) and ta.dtype == np.uint8 and np.array_equal(ta, tb)


def test_textures_differ_between_objects_and_break_symmetries() -> None:
    tex = {
        o.obj_id: textures.make_texture(o) for o in (by_name("Corn"), by_name("Cherries"), by_name("Butter"))
    }
    assert not np.array_equal(tex[7], tex[4])  # same can shape, different labels
    c0, r0, c1, r1 = shapes.cell_pixels(shapes.BOX_CELLS["-y"])
    front = tex[3][r0:r1, c0:c1].astype(float)
    c0, r0, c1, r1 = shapes.cell_pixels(shapes.BOX_CELLS["+y"])
    back = tex[3][r0:r1, c0:c1].astype(float)
    assert np.abs(front - back).mean() > 20  # a 180-degree turn about z shows a different face
    assert np.abs(front - front[::-1, ::-1]).mean() > 20  # the front is not point-symmetric
    c0, r0, c1, r1 = shapes.cell_pixels(shapes.REV_CELLS["side"])
    band = tex[7][r0:r1, c0:c1].astype(float)
    assert np.abs(band - np.roll(band, band.shape[1] // 2, axis=1)).mean() > 20  # turn about the can's axis


def test_ply_round_trip_keeps_vertices_faces_and_uvs(models: dict[int, ObjectModel]) -> None:
    assert sorted(models) == list(range(1, 29))
    for obj in HOPE_OBJECTS:
        m = models[obj.obj_id]
        V, F, UV = shapes.build_mesh(obj)
        assert m.name == obj.name
        assert np.allclose(m.vertices, V, atol=1e-7, rtol=0)  # float32 mm in the file
        assert np.array_equal(m.faces, F)
        assert m.uv is not None and np.allclose(m.uv, UV, atol=1e-6, rtol=0)
        assert m.texture is not None and m.texture.shape == (512, 512, 3) and m.texture.dtype == np.uint8
        assert m.normals is not None and np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-5)
        assert len(m.rgba) == 4 and all(0.0 <= c <= 1.0 for c in m.rgba)


def test_ply_header_matches_bop_style(built: Path) -> None:
    head = (built / "models" / "obj_000001.ply").read_bytes()[:600].split(b"end_header")[0].decode()
    assert head.startswith("ply\nformat binary_little_endian 1.0\ncomment TextureFile obj_000001.png\n")
    for prop in ("x", "y", "z", "nx", "ny", "nz", "texture_u", "texture_v"):
        assert f"property float {prop}\n" in head
    assert "property list uchar int vertex_indices" in head
    assert (built / "models" / "obj_000001.png").is_file()


def test_models_info_matches_the_meshes(built: Path, models: dict[int, ObjectModel]) -> None:
    info = json.loads((built / "models" / "models_info.json").read_text())
    geo = json.loads((built / "models" / build.GEOMETRIC_INFO_NAME).read_text())
    assert sorted(info, key=int) == [str(i) for i in range(1, 29)]
    for obj in HOPE_OBJECTS:
        e = info[str(obj.obj_id)]
        assert "symmetries_discrete" not in e and "symmetries_continuous" not in e  # as BOP lists for HOPE
        V = models[obj.obj_id].vertices * 1000.0
        brute = math.sqrt(
            max(float(((V[i : i + 256, None] - V[None]) ** 2).sum(-1).max()) for i in range(0, len(V), 256))
        )
        assert math.isclose(e["diameter"], brute, abs_tol=1e-6)
        assert math.isclose(models[obj.obj_id].diameter, brute / 1000.0, abs_tol=1e-9)
        for k, a in enumerate("xyz"):
            assert math.isclose(e[f"size_{a}"], obj.size[k] * 1000.0, abs_tol=1e-6)
            assert math.isclose(e[f"min_{a}"], V[:, k].min(), abs_tol=1e-4)
        assert geo[str(obj.obj_id)]["diameter"] == e["diameter"]


def test_geometric_symmetries_map_the_shape_onto_itself(built: Path, models: dict[int, ObjectModel]) -> None:
    from scipy.spatial import cKDTree

    geo = json.loads((built / "models" / build.GEOMETRIC_INFO_NAME).read_text())
    for obj in HOPE_OBJECTS:
        e = geo[str(obj.obj_id)]
        assert e.get("symmetries_discrete") or e.get("symmetries_continuous"), obj.name
        if obj.is_revolution and obj.size[0] == obj.size[1]:
            assert e["symmetries_continuous"] == [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]
        V = models[obj.obj_id].vertices
        tree = cKDTree(V)
        for S in e.get("symmetries_discrete", []):
            S = np.asarray(S).reshape(4, 4)
            assert np.allclose(S[3], [0, 0, 0, 1]) and np.allclose(S[:3, :3] @ S[:3, :3].T, np.eye(3))
            moved = V @ S[:3, :3].T + S[:3, 3] / 1000.0
            assert tree.query(moved)[0].max() < 1e-6, obj.name


def test_build_is_byte_identical_on_rebuild(built: Path, tmp_path: Path) -> None:
    build.build_assets(tmp_path)
    files_a = sorted(p.relative_to(built) for p in built.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) == 28 * 5 + 2
    for rel in files_a:
        assert (built / rel).read_bytes() == (tmp_path / rel).read_bytes(), rel
    assert sum((built / rel).stat().st_size for rel in files_a) < 15e6


def test_bundled_assets_are_up_to_date(built: Path) -> None:
    """The committed assets/hope geometry equals a fresh build (textures depend on the Pillow version)."""
    bundled = default_models_dir()
    if not bundled.is_dir():
        pytest.skip("assets/hope not generated")
    for name in ["models_info.json", build.GEOMETRIC_INFO_NAME] + [f"obj_{i:06d}.ply" for i in range(1, 29)]:
        assert (bundled / name).read_bytes() == (built / "models" / name).read_bytes(), name
    assert len(load_models(obj_ids=[3])[3].vertices) == len(shapes.build_mesh(by_id(3))[0])


def test_mujoco_obj_matches_the_ply(built: Path, models: dict[int, ObjectModel]) -> None:
    lines = (built / "mujoco" / "obj_000011.obj").read_text().splitlines()
    v = np.array([[float(t) for t in ln.split()[1:]] for ln in lines if ln.startswith("v ")])
    vt = np.array([[float(t) for t in ln.split()[1:]] for ln in lines if ln.startswith("vt ")])
    assert np.allclose(v, models[11].vertices, atol=1e-6) and np.allclose(vt, models[11].uv, atol=1e-6)
    assert sum(ln.startswith("f ") for ln in lines) == len(models[11].faces)


def test_mujoco_spec_takes_model_arrays_and_texture(models: dict[int, ObjectModel]) -> None:
    """MjSpec mesh from arrays (texcoord v flipped) + texture from pixel data; the label renders upright."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    mujoco = pytest.importorskip("mujoco")
    m = models[3]  # Butter, a box: its front (-y) face is drawn by the test's own texture below
    tex = np.zeros((512, 512, 3), np.uint8)
    c0, r0, c1, r1 = shapes.cell_pixels(shapes.BOX_CELLS["-y"])
    tex[r0 : (r0 + r1) // 2, c0:c1] = (255, 0, 0)  # upper half of the front cell: red
    tex[(r0 + r1) // 2 : r1, c0:c1] = (0, 0, 255)  # lower half: blue
    spec = mujoco.MjSpec()
    uv = m.uv.copy()
    uv[:, 1] = 1.0 - uv[:, 1]  # MuJoCo's texcoord v runs down the image
    spec.add_mesh(
        name="butter",
        uservert=m.vertices.ravel().tolist(),
        userface=m.faces.ravel().tolist(),
        usertexcoord=uv.ravel().tolist(),
        usernormal=m.normals.ravel().tolist(),
    )
    spec.add_texture(
        name="label", type=mujoco.mjtTexture.mjTEXTURE_2D, width=512, height=512, nchannel=3, data=tex.ravel()
    )
    mat = spec.add_material(name="label", emission=1.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "label"
    body = spec.worldbody.add_body(name="butter", pos=[0.0, 0.0, 0.1])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="butter", material="label")
    spec.worldbody.add_camera(name="front", pos=[0.0, -0.4, 0.1], xyaxes=[1, 0, 0, 0, 0, 1], fovy=30)
    model = spec.compile()
    assert model.nmesh == 1 and model.mesh_vertnum[0] == len(m.vertices) and model.ntex == 1
    assert np.array_equal(model.tex_data[: 512 * 512 * 3].reshape(512, 512, 3), tex)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # MuJoCo re-centres the mesh but the geom frame compensates: world vertices = body pose * model vertices
    Vw = data.geom_xpos[0] + model.mesh_vert @ data.geom_xmat[0].reshape(3, 3).T
    assert np.allclose(Vw.min(0), m.vertices.min(0) + [0, 0, 0.1], atol=1e-6)
    try:
        renderer = mujoco.Renderer(model, 120, 160)
    except Exception as exc:  # no OpenGL on this machine
        pytest.skip(f"no MuJoCo rendering: {exc}")
    renderer.update_scene(data, camera="front")
    img = renderer.render()
    renderer.close()
    h = 0.4 * math.tan(math.radians(15))  # half the visible height at the box's front
    row = lambda z: int(round(60 - 60 * z / h))  # noqa: E731 - image row of height z (m) above the centre
    top, bottom = img[row(0.025), 80].astype(int), img[row(-0.025), 80].astype(int)
    assert top[0] > 150 and top[2] < 80, top  # upper half red: v not flipped upside down
    assert bottom[2] > 150 and bottom[0] < 80, bottom


def test_user_mesh_model_files_carry_normals_and_go_through_the_bop_writer(tmp_path: Path) -> None:
    """The PLY written for a user mesh has trimesh's unit vertex normals (not zeros, which bop_toolkit's
    renderer would shade black) and its models_info entry comes from posebop's writer."""
    from posebop.models import read_models_info, read_ply
    from synth.config import UserMeshConfig
    from synth.objects.user_meshes import add_models_to_folder, load_user_mesh

    src = tmp_path / "cyl.stl"
    trimesh.creation.cylinder(radius=20.0, height=50.0, sections=24).export(src)  # mm
    model = load_user_mesh(UserMeshConfig(path=src, obj_id=40, scale=0.001))
    folder = tmp_path / "models"
    folder.mkdir()
    (folder / "models_info.json").write_text(json.dumps({"3": {"diameter": 10.0, "min_x": -1.0, "size_x": 2.0,
                                                              "min_y": -1.0, "size_y": 2.0, "min_z": -1.0,
                                                              "size_z": 2.0}}))
    add_models_to_folder(folder, [model])
    mesh = read_ply(folder / "obj_000040.ply")
    assert mesh.normals is not None and np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
    expected = trimesh.load(src, force="mesh", process=False).vertex_normals
    assert np.allclose(mesh.normals, expected, atol=1e-6)
    infos = read_models_info(folder / "models_info.json")
    assert sorted(infos) == [3, 40] and infos[3].diameter == 0.01
    assert np.allclose(infos[40].bbox_size, [0.04, 0.04, 0.05], atol=1e-9)
    assert infos[40].diameter == pytest.approx(model.diameter)
