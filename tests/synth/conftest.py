"""Tiny real datasets for the generator tests (real MuJoCo rendering at 160x120)."""

from pathlib import Path

import pytest

from synth.config import load_config

TINY = [
    "name=Tiny", "scenes=1", "seed=3", "scene.frames=3",
    "scene.camera.intrinsics={width: 160, height: 120, fx: 153.55, fy: 153.55, cx: 81.44, cy: 59.59}",
    "scene.objects.count=[4, 4]",
]


def tiny_config(*extra: str):
    return load_config(None, [*TINY, *extra])


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    from synth.generate import generate_dataset

    out = tmp_path_factory.mktemp("tiny") / "Tiny"
    generate_dataset(tiny_config(), out, workers=1, progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_dynamic_dataset(tmp_path_factory) -> Path:
    """Objects on DMP paths, motion blur and an occluder in front of the camera (the dynamic dataset's kind)."""
    from synth.generate import generate_dataset

    out = tmp_path_factory.mktemp("tiny-dynamic") / "TinyDynamic"
    cfg = tiny_config("name=TinyDynamic", "scene.objects.motion=dmp", "scene.frames=4",
                      "scene.camera.trajectory={radius: 1.0, target: [0, 0, 0.5], elevation_deg: [10, 50]}",
                      "scene.blur={fraction: 0.5, exposure_s: 0.02, subframes: 4}",
                      "scene.occluders={count: 1, intervals: [[0.0, 0.05]]}")
    generate_dataset(cfg, out, workers=1, progress=False)
    return out
