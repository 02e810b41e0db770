"""Camera trajectory kinds (``scene.camera.trajectory.kind``), one module each behind one interface.

A kind's module defines ``motion(tc, fps, times, sub_times, rng, rng_meas) -> CameraMotion`` (the camera poses of
one scene) and ``depth_reach(tc, region) -> (metres, how) | None`` (how far the camera can see an object, for the
depth-range check before anything is rendered; None when it cannot be bounded from the config). A new kind is one
file here and one line in :data:`KINDS`; the config's choices come from :data:`KINDS`, so an unknown kind is
refused when the config is loaded.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

# kind name -> module (imported when a scene uses it)
KINDS: dict[str, str] = {
    "hemisphere": "synth.motion.cameras.hemisphere",
    "robot": "synth.motion.cameras.robot",
    "file": "synth.motion.cameras.file",
}

# () -> (the 8 corners (8, 3) of the box the objects occupy, in m, world frame; a name for it in messages)
Region = Callable[[], tuple[np.ndarray, str]]


@dataclass(frozen=True)
class CameraMotion:
    """The camera of one scene: ``T_wc`` (F, 4, 4) at the frame times; ``sub`` (S, 4, 4) at the sub-frame times
    (None: interpolated from ``T_wc``); ``measured`` (F, 4, 4) the poses the dataset reports (None: ``T_wc`` with
    the config's ``measured_noise``); ``extra`` arrays for the scene's HDF5."""

    T_wc: np.ndarray
    sub: np.ndarray | None = None
    measured: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def camera_kind(name: str) -> ModuleType:
    """The module of the registered kind ``name``; ValueError naming the choices otherwise."""
    if name not in KINDS:
        raise ValueError(f"unknown camera trajectory kind '{name}' (choose from {', '.join(KINDS)})")
    return importlib.import_module(KINDS[name])
