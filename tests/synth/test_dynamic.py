"""Dynamic scenes: motion blur, occluders, robot camera, measured poses, interrupted generation."""

import copy
import filecmp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from posebop.images import read_mask, read_rgb
from posebop.scene import read_scene_gt_info
from synth.cli import main as synth_main
from synth.generate import generate_dataset, load_scene_models, render_scene
from synth.motion.robot import camera_poses, load_panda  # noqa: F401  (pinocchio model cached for the test)
from synth.plan import plan_scene
from synth.validate import validate_dataset
from tests.synth.conftest import TINY, tiny_config

ROOT = Path(__file__).resolve().parents[2]


def _translated(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] += d
    return out


def test_blurred_frame_differs_only_where_something_moves_and_more_where_faster(tmp_path):
    """Three objects side by side in front of a fixed camera: still, slow and fast (same direction)."""
    cfg = tiny_config("scene.objects.ids=[Butter]", "scene.objects.count=[3, 3]", "scene.frames=1",
                      "scene.blur={fraction: 1.0, exposure_s: 0.05, subframes: 16}")
    models = load_scene_models(cfg)
    plan = plan_scene(cfg, 0, models)
    T_wc = plan.T_wc[0]
    right, up = T_wc[:3, 0], -T_wc[:3, 1]
    centre = T_wc[:3, 3] + 0.3 * T_wc[:3, 2]  # above the table (the camera is 0.5 m from its centre)
    base = plan.T_wo[0, 0].copy()
    base[:3, :3] = T_wc[:3, :3] @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])  # facing the camera
    for i, dx in enumerate((-0.07, 0.0, 0.07)):
        plan.T_wo[0, i] = _translated(base, centre - base[:3, 3] + dx * right)
    S = len(plan.subframes[0][0])
    offsets = np.linspace(-0.5, 0.5, S)
    T_wo_sub = np.stack([plan.T_wo[0]] * S)
    for s in range(S):
        T_wo_sub[s, 1] = _translated(plan.T_wo[0, 1], offsets[s] * 0.01 * up)  # 0.2 m/s over 50 ms
        T_wo_sub[s, 2] = _translated(plan.T_wo[0, 2], offsets[s] * 0.04 * up)  # 0.8 m/s
    plan.subframes[0] = (np.stack([T_wc] * S), T_wo_sub, plan.subframes[0][2])
    render_scene(cfg, plan, models, tmp_path / "blur")
    sharp = copy.copy(plan)
    sharp.subframes = {}
    render_scene(cfg, sharp, models, tmp_path / "sharp")
    a = read_rgb(tmp_path / "blur/rgb/000000.png").astype(float)
    b = read_rgb(tmp_path / "sharp/rgb/000000.png").astype(float)
    diff = np.abs(a - b).sum(axis=2)
    masks = [read_mask(tmp_path / f"sharp/mask/000000_{i:06d}.png") for i in range(3)]
    W = diff.shape[1]
    columns = [(slice(None), slice(0, W // 3 + 8)), (slice(None), slice(W // 3 + 8, 2 * W // 3 - 8)),
               (slice(None), slice(2 * W // 3 - 8, W))]
    per_object = [diff[c].sum() for c in columns]
    assert all(m.sum() > 100 for m in masks)
    assert per_object[0] < 0.02 * per_object[2]  # the still object (and the background) do not change
    assert per_object[1] > 5 * max(per_object[0], 1.0)
    assert per_object[2] > 1.5 * per_object[1]  # faster motion, more blur
    # ground truth is the mid-exposure pose: identical files
    assert (tmp_path / "blur/scene_gt.json").read_text() == (tmp_path / "sharp/scene_gt.json").read_text()


def test_occluder_in_front_of_an_object_lowers_its_visib_fract_and_shows_in_mask_visib(tmp_path):
    cfg = tiny_config("scene.objects.ids=[Cookies]", "scene.objects.count=[1, 1]", "scene.frames=2",
                      "scene.occluders={count: 1, frame: camera, distance: 0.2, jitter: 0.0, "
                      "half_size: [0.02, 0.02, 0.002], intervals: [[0.0, 0.01]]}")
    models = load_scene_models(cfg)
    plan = plan_scene(cfg, 0, models)
    assert plan.box_present[:, 0].tolist() == [True, False]
    T_wc = plan.T_wc[0]
    plan.T_wc[1] = T_wc
    T = plan.T_wo[0, 0].copy()
    T[:3, 3] = T_wc[:3, 3] + 0.35 * T_wc[:3, 2]  # on the optical axis, behind the occluder, above the table
    plan.T_wo[:, 0] = T
    plan.T_wb[1] = plan.T_wb[0]
    render_scene(cfg, plan, models, tmp_path)
    info = read_scene_gt_info(tmp_path / "scene_gt_info.json")
    with_box, without = info[0][0], info[1][0]
    assert without.visib_fract > 0.95
    assert with_box.visib_fract < without.visib_fract - 0.1
    visib = read_mask(tmp_path / "mask_visib/000000_000000.png")
    full = read_mask(tmp_path / "mask/000000_000000.png")
    assert np.array_equal(full, read_mask(tmp_path / "mask/000001_000000.png"))  # occlusion ignored in mask
    h, w = visib.shape
    assert full[h // 2, w // 2] and not visib[h // 2, w // 2]  # the box covers the image centre
    assert read_rgb(tmp_path / "rgb/000000.png")[h // 2, w // 2].max() < 30  # and it is black


def test_robot_camera_pose_is_forward_kinematics_with_hand_eye_and_measured_pose_is_recorded(tmp_path):
    cfg = tiny_config("scene.camera.trajectory.kind=robot", "scene.frames=2")
    generate_dataset(cfg, tmp_path / "robot", progress=False)
    with h5py.File(tmp_path / "robot/test/000000/scene_extra.h5") as f:
        q, T_wc, T_meas, T_fc = f["robot_joints"][:], f["T_wc"][:], f["T_wc_measured"][:], f["T_flange_cam"][:]
    from synth.config import RobotConfig
    from synth.motion.robot import base_pose

    expected = camera_poses(q, base_pose(RobotConfig()), T_fc)
    assert np.allclose(T_wc, expected, atol=1e-9)
    err = np.linalg.norm(T_meas[:, :3, 3] - T_wc[:, :3, 3], axis=1)
    assert np.all(err > 1e-5) and np.all(err < 0.03)
    assert validate_dataset(tmp_path / "robot").ok


def test_free_camera_measured_pose_has_the_configured_noise():
    cfg = tiny_config("scene.frames=200", "scene.camera.trajectory.measured_noise={sigma_t: 0.002, sigma_r_deg: 0.5}")
    plan = plan_scene(cfg, 0, load_scene_models(cfg))
    dt = np.einsum("nji,nj->ni", plan.T_wc[:, :3, :3], plan.T_wc_measured[:, :3, 3] - plan.T_wc[:, :3, 3])
    assert np.std(dt) == pytest.approx(0.002, rel=0.2)
    noiseless = plan_scene(tiny_config("scene.frames=200"), 0, load_scene_models(cfg))
    assert np.array_equal(noiseless.T_wc_measured, noiseless.T_wc)
    assert np.array_equal(noiseless.T_wc, plan.T_wc)  # the noise stream does not change the path


def _cmd(out: Path, scenes: int) -> list[str]:
    args = [sys.executable, "-m", "synth", "generate", "demo_static", "--out",
            str(out), "--quiet", "--num-scenes", str(scenes)]
    for s in [*TINY, "scene.frames=12", "scene.blur={fraction: 0.5, subframes: 4}"]:
        args += ["--set", s]
    return args


def test_killed_generation_resumes_to_the_same_files_as_an_uninterrupted_run(tmp_path):
    env = {k: v for k, v in os.environ.items()}
    scenes = 6  # enough that the kill lands while scenes are left, however fast the machine
    ref = tmp_path / "ref"
    subprocess.run(_cmd(ref, scenes), check=True, env=env, cwd=ROOT, capture_output=True, timeout=300)
    out = tmp_path / "killed"
    proc = subprocess.Popen(_cmd(out, scenes), env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "test" / "000001").exists():
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)  # inside a later scene
    proc.wait()
    names = sorted(p.name for p in (out / "test").iterdir())
    assert "000001" in names and all(n.isdigit() or n.startswith(".tmp-") for n in names)
    finished = [n for n in names if n.isdigit()]
    assert len(finished) < scenes, "the run was over before the kill: nothing to resume"
    subprocess.run(_cmd(out, scenes), check=True, env=env, cwd=ROOT, capture_output=True, timeout=300)
    assert sorted(p.name for p in (out / "test").iterdir()) == [f"{k:06d}" for k in range(scenes)]
    files = sorted(str(p.relative_to(ref)) for p in ref.rglob("*") if p.is_file() and p.suffix in (".png", ".json"))
    _, mismatch, errors = filecmp.cmpfiles(ref, out, files, shallow=False)
    assert len(files) > 50 and mismatch == [] and errors == []


def test_typo_in_a_nested_key_is_named(tmp_path, capsys):
    cfg = tmp_path / "typo.yaml"
    cfg.write_text("scene:\n  blur:\n    fracton: 0.2\n")
    assert synth_main(["generate", str(cfg), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "scene.blur.fracton: unknown key" in capsys.readouterr().err


def test_user_mesh_scene_from_the_example_config_renders_and_validates(tmp_path):
    from synth.bundled import bundled_config
    from synth.config import load_config

    cfg = load_config(bundled_config("custom_scene"),
                      [*TINY[1:], "scene.objects.ids=[]", "scene.objects.count=[2, 2]", "scene.frames=2",
                       "scene.camera.trajectory.kind=hemisphere"])
    generate_dataset(cfg, tmp_path / "mug", progress=False)
    gt = (tmp_path / "mug/test/000000/scene_gt.json").read_text()
    assert '"obj_id": 101' in gt
    assert (tmp_path / "mug/models/obj_000101.ply").is_file()
    report = validate_dataset(tmp_path / "mug")
    assert report.ok, str(report)


def test_trajectory_files_drive_objects_and_camera(tmp_path):
    from posebop.scene import read_scene_gt
    from synth.motion.camera_paths import look_at

    n = 3
    T_wc = np.stack([look_at(np.array([0.4 + 0.01 * k, 0.1, 0.3]), np.zeros(3)) for k in range(n)])
    T_wo = np.tile(np.eye(4), (n, 2, 1, 1))
    T_wo[:, 0, :3, 3] = [[0.0, 0.0, 0.05 + 0.01 * k] for k in range(n)]
    T_wo[:, 1, :3, 3] = [0.05, -0.08, 0.04]
    np.savez(tmp_path / "objects.npz", T_wo=T_wo, obj_ids=np.array([3, 14]))
    np.savez(tmp_path / "camera.npz", T_wc=T_wc)
    cfg = tiny_config(f"scene.frames={n}", "scene.objects.motion=file",
                      f"scene.objects.trajectory_file={tmp_path / 'objects.npz'}",
                      "scene.camera.trajectory.kind=file", f"scene.camera.trajectory.file={tmp_path / 'camera.npz'}")
    generate_dataset(cfg, tmp_path / "file", progress=False)
    gt = read_scene_gt(tmp_path / "file/test/000000/scene_gt.json")
    for k in range(n):
        assert [g.obj_id for g in gt[k]] == [3, 14]
        assert np.allclose(gt[k][0].T_co, np.linalg.inv(T_wc[k]) @ T_wo[k, 0], atol=1e-6)


def test_a_missing_trajectory_file_is_a_config_error(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("scene:\n  objects:\n    motion: file\n    trajectory_file: nowhere.npz\n")
    assert synth_main(["generate", str(cfg), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "nowhere.npz" in capsys.readouterr().err and not (tmp_path / "o").exists()
