"""The scene/dataset configuration schema (YAML), its defaults and its validation.

Every key is documented in ``docs/config.md``; ``configs/`` holds examples. Loading goes through
:func:`load_config`, which applies ``--set key=value`` overrides and names the file and key of any problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from synth.schema import ConfigError, apply_override, bounded, from_dict, load_yaml, to_dict

ObjectRef = int | str


@dataclass(frozen=True)
class IntrinsicsConfig:
    """Pinhole camera; defaults are the RealSense D415 of HOPE-Video (design.md section 2)."""

    width: int = bounded(640, 16, 4096)
    height: int = bounded(480, 16, 4096)
    fx: float = bounded(614.193, 1.0, 1e5)
    fy: float = bounded(614.193, 1.0, 1e5)
    cx: float = 326.268
    cy: float = 238.851

    def scaled(self, width: int, height: int) -> IntrinsicsConfig:
        sx, sy = width / self.width, height / self.height
        return IntrinsicsConfig(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                                (self.cy + 0.5) * sy - 0.5)


@dataclass(frozen=True)
class CameraPathConfig:
    """A smooth random walk on a hemisphere around ``target`` (metres, world frame; table top is z = 0)."""

    kind: Literal["hemisphere"] = "hemisphere"
    radius: float = bounded(0.5, 0.05, 10.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    elevation_deg: tuple[float, float] = bounded((25.0, 75.0), 5.0, 85.0)
    angular_speed_deg: float = bounded(12.0, 0.0, 180.0, "typical speed along the sphere, deg/s")
    smoothness_s: float = bounded(0.6, 0.05, 10.0, "time scale of speed changes, s")

    def check(self) -> None:
        lo, hi = self.elevation_deg
        if lo > hi:
            raise ConfigError(f"elevation_deg: lower bound {lo} exceeds upper bound {hi}")


@dataclass(frozen=True)
class CameraConfig:
    intrinsics: IntrinsicsConfig = field(default_factory=IntrinsicsConfig)
    trajectory: CameraPathConfig = field(default_factory=CameraPathConfig)


@dataclass(frozen=True)
class ObjectsConfig:
    """Which objects a scene has: ``ids`` are HOPE ids or names (or ``all``); ``count`` is drawn uniformly in
    ``[min, max]`` from ``ids`` with replacement. Static objects rest on the table in a square of side
    ``count x spacing`` (grown when they do not fit), on natural faces, with random yaw."""

    ids: Literal["all"] | tuple[ObjectRef, ...] = "all"
    count: tuple[int, int] = bounded((5, 10), 1, 50)
    spacing: float = bounded(0.04, 0.005, 1.0)
    gap: float = bounded(0.005, 0.0, 0.5, "minimum gap between footprints, m")

    def check(self) -> None:
        if self.count[0] > self.count[1]:
            raise ConfigError(f"count: min {self.count[0]} exceeds max {self.count[1]}")
        if isinstance(self.ids, tuple) and not self.ids:
            raise ConfigError("ids: empty list")


@dataclass(frozen=True)
class RenderConfig:
    backend: Literal["auto", "egl", "osmesa"] = "auto"
    shadows: bool = False
    depth_scale: float = bounded(0.1, 1e-3, 10.0, "depth_mm = png value x depth_scale")
    ambient: float = bounded(0.35, 0.0, 1.0)


@dataclass(frozen=True)
class SceneConfig:
    frames: int = bounded(351, 1, 100000)
    fps: float = bounded(30.0, 0.1, 1000.0)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    render: RenderConfig = field(default_factory=RenderConfig)


@dataclass(frozen=True)
class DatasetConfig:
    """A whole dataset: ``scenes`` scenes, all drawn from ``seed``."""

    name: str = "SynthHOPE"
    split: str = "test"
    scenes: int = bounded(10, 1, 100000)
    seed: int = bounded(0, 0, 2**63 - 1)
    models_dir: Path | None = None
    symmetries: Literal["none", "geometric"] = "none"
    targets_visib_min: float = bounded(0.1, 0.0, 1.0, "visib_fract threshold of test_targets_bop19.json")
    scene: SceneConfig = field(default_factory=SceneConfig)

    def check(self) -> None:
        if "_" in self.name or not self.name:
            raise ConfigError(f"name: '{self.name}' must be non-empty without '_' (BOP results file names)")
        if math.isnan(self.scene.fps):
            raise ConfigError("scene.fps: not a number")


def config_from_dict(data: dict, source: str = "<config>") -> DatasetConfig:
    """Validate a plain dict; errors read ``SOURCE: key.path: problem``."""
    try:
        return from_dict(DatasetConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path: Path | None, overrides: list[str] | tuple[str, ...] = ()) -> DatasetConfig:
    """Load a YAML config (``None`` = all defaults) with ``key=value`` overrides applied on top."""
    data = load_yaml(path) if path is not None else {}
    source = str(path) if path is not None else "<defaults>"
    for assignment in overrides:
        try:
            apply_override(data, assignment)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    cfg = config_from_dict(data, source)
    if cfg.models_dir is not None and path is not None and not cfg.models_dir.is_absolute():
        cfg = replace(cfg, models_dir=(Path(path).parent / cfg.models_dir).resolve())
    return cfg


def config_to_dict(cfg: DatasetConfig) -> dict:
    return to_dict(cfg)
