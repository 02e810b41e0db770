"""Render backends give the same pictures; a user's own BOP models folder renders instead of the bundled one."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import trimesh

from posebop.images import read_mask, read_rgb
from synth.generate import generate_dataset
from synth.validate import validate_dataset
from tests.synth.conftest import TINY, tiny_config

ROOT = Path(__file__).resolve().parents[2]


def _generate_with(backend: str, out: Path) -> None:
    code = ("import sys; from synth.cli import main; sys.exit(main(sys.argv[1:]))")
    args = [sys.executable, "-c", code, "generate", "demo_static", "--out", str(out),
            "--backend", backend, "--quiet"]
    for s in [*TINY, "scene.frames=1"]:
        args += ["--set", s]
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "SYNTH_GL")}
    subprocess.run(args, check=True, env=env, cwd=ROOT, capture_output=True, timeout=300)


def test_egl_and_osmesa_render_the_same_scene(tmp_path):
    _generate_with("egl", tmp_path / "egl")
    _generate_with("osmesa", tmp_path / "osmesa")
    a = read_rgb(tmp_path / "egl/test/000000/rgb/000000.png").astype(int)
    b = read_rgb(tmp_path / "osmesa/test/000000/rgb/000000.png").astype(int)
    assert a.std() > 10  # a real picture
    assert np.abs(a - b).mean() < 2.0
    assert (tmp_path / "egl/test/000000/scene_gt_info.json").read_text() == \
        (tmp_path / "osmesa/test/000000/scene_gt_info.json").read_text()


def _write_models_folder(folder: Path) -> None:
    """Two vertex-coloured objects in a BOP models folder, as a user would bring (PLY in mm, ascii)."""
    folder.mkdir(parents=True)
    info = {}
    for obj_id, mesh in ((1, trimesh.creation.box((60.0, 40.0, 90.0))),
                         (2, trimesh.creation.cylinder(radius=30.0, height=80.0, sections=32))):
        mesh.visual.vertex_colors = np.tile([200, 40 * obj_id, 30, 255], (len(mesh.vertices), 1))
        mesh.export(folder / f"obj_{obj_id:06d}.ply", encoding="ascii")
        lo, hi = mesh.bounds
        info[str(obj_id)] = {"diameter": float(np.linalg.norm(hi - lo)), "min_x": lo[0], "min_y": lo[1],
                             "min_z": lo[2], "size_x": hi[0] - lo[0], "size_y": hi[1] - lo[1],
                             "size_z": hi[2] - lo[2]}
    (folder / "models_info.json").write_text(json.dumps(info))


def test_a_users_bop_models_folder_is_rendered_instead_of_the_bundled_one(tmp_path):
    models = tmp_path / "my_models"
    _write_models_folder(models)
    out = tmp_path / "own"
    generate_dataset(tiny_config(f"models_dir={models}", "scene.objects.count=[2, 2]"), out, progress=False)
    gt = json.loads((out / "test/000000/scene_gt.json").read_text())
    assert {g["obj_id"] for g in gt["0"]} <= {1, 2}
    assert sorted(p.name for p in (out / "models").glob("*.ply")) == ["obj_000001.ply", "obj_000002.ply"]
    assert read_mask(out / "test/000000/mask_visib/000000_000000.png").sum() > 0
    report = validate_dataset(out)
    assert report.ok, str(report)
