"""The imperfect camera (scene.sensor): off by default without a trace in the dataset's files, deterministic per
seed when on, and noise of the modelled kind (depth sigma growing with distance, holes at depth edges and on dark
surfaces, quantised disparity; signal-dependent RGB noise)."""

import filecmp
from pathlib import Path

import numpy as np
import pytest

from synth.camera_noise import frame_rng, noisy_depth, noisy_rgb
from synth.config import SensorConfig, config_to_dict
from tests.synth.conftest import tiny_config


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _same_tree(a: Path, b: Path) -> bool:
    fa, fb = _files(a), _files(b)
    return fa == fb and all(filecmp.cmp(a / f, b / f, shallow=False) for f in fa)


def _generate(tmp_path, name, *extra) -> Path:
    from synth.generate import generate_dataset

    out = tmp_path / name
    generate_dataset(tiny_config("scene.frames=2", *extra), out, workers=1, progress=False)
    return out


def test_sensor_off_leaves_no_trace(tiny_dataset):
    assert "sensor" not in config_to_dict(tiny_config())["scene"]
    assert "sensor" not in (tiny_dataset / "dataset_config.yaml").read_text()
    assert "sensor" not in (tiny_dataset / "dataset_fingerprint.json").read_text()


def test_sensor_off_gives_byte_identical_files(tmp_path):
    """An explicit sensor section that is off writes exactly the files of a config without one."""
    a = _generate(tmp_path, "A")
    b = _generate(tmp_path, "B", "scene.sensor={enabled: false}")
    assert _same_tree(a, b)


def test_sensor_on_is_deterministic_per_seed_and_changes_images_only(tmp_path):
    clean = _generate(tmp_path, "C")
    on1 = _generate(tmp_path, "N1", "scene.sensor={enabled: true}")
    on2 = _generate(tmp_path, "N2", "scene.sensor={enabled: true}")
    assert _same_tree(on1, on2)
    other = _generate(tmp_path, "N3", "scene.sensor={enabled: true}", "seed=4")
    sc = Path("test/000000")
    assert (on1 / sc / "rgb/000000.png").read_bytes() != (other / sc / "rgb/000000.png").read_bytes()
    for sub in ("rgb/000000.png", "depth/000001.png"):
        assert (on1 / sc / sub).read_bytes() != (clean / sc / sub).read_bytes()
    # ground truth is the true geometry's: the same with and without the sensor
    for f in ("scene_gt.json", "scene_gt_info.json", "scene_camera.json"):
        assert (on1 / sc / f).read_bytes() == (clean / sc / f).read_bytes()


def test_a_dataset_made_through_the_sensor_validates_without_the_depth_checks(tmp_path, tiny_dataset):
    from synth.validate import validate_dataset

    report = validate_dataset(_generate(tmp_path, "N", "scene.sensor={enabled: true}"))
    assert report.ok, str(report)
    assert "imperfect camera" in report.note and report.note in str(report)
    assert validate_dataset(tiny_dataset).note == ""  # the exact render's depth: every check


def test_same_frame_same_noise_other_frame_other_noise():
    a = frame_rng(0, 1, 5).random(4)
    assert np.array_equal(a, frame_rng(0, 1, 5).random(4))
    assert not np.array_equal(a, frame_rng(0, 1, 6).random(4))
    assert not np.array_equal(a, frame_rng(0, 2, 5).random(4))


@pytest.fixture
def planes():
    """Two fronto-parallel planes (0.5 m left, 2 m right) and a dark strip."""
    depth = np.full((200, 400), 0.5)
    depth[:, 200:] = 2.0
    rgb = np.full((200, 400, 3), 150, np.uint8)
    rgb[:20] = 5
    return depth, rgb


def test_depth_noise_grows_with_distance_and_is_quantised(planes):
    depth, rgb = planes
    cfg = SensorConfig(enabled=True, edge_hole_prob=0.0, dark_hole_prob=0.0)
    out = noisy_depth(depth, rgb, cfg, frame_rng(0, 0, 0))
    near, far = out[50:, 20:180], out[50:, 220:380]
    s_near, s_far = near.std(), far.std()
    fb = cfg.focal_px * cfg.baseline_m
    # sigma_z = z^2 sigma_d / (f b): the model's own prediction within 20 %
    for s, z in ((s_near, 0.5), (s_far, 2.0)):
        assert s == pytest.approx(z * z * cfg.disparity_sigma_px / fb, rel=0.2)
    disp = fb / far.ravel()
    assert np.allclose(disp / cfg.disparity_step_px, np.rint(disp / cfg.disparity_step_px), atol=1e-6)


def test_depth_holes_at_edges_and_on_dark_surfaces(planes):
    depth, rgb = planes
    cfg = SensorConfig(enabled=True)
    out = noisy_depth(depth, rgb, cfg, frame_rng(0, 0, 0))
    holes = out == 0
    assert holes[50:, 197:203].mean() > 0.4  # at the depth edge
    assert holes[:20].mean() == pytest.approx(cfg.dark_hole_prob, abs=0.05)  # on the dark strip
    assert holes[50:, 20:180].mean() == 0.0  # nowhere else


def test_rgb_noise_is_signal_dependent():
    cfg = SensorConfig(enabled=True, exposure_jitter=0.0, white_balance_jitter=0.0)
    img = np.zeros((100, 200, 3), np.uint8)
    img[:, 100:] = 200
    out = noisy_rgb(img, cfg, frame_rng(0, 0, 0)).astype(float)
    dark, bright = out[:, 10:90, 1], out[:, 110:190, 1]
    assert bright.std() > 2 * dark.std()
    assert bright.std() == pytest.approx(np.sqrt(cfg.shot_noise * 200 + cfg.read_noise ** 2), rel=0.15)
