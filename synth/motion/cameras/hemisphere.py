"""``kind: hemisphere``: a random walk on a sphere around ``target``, looking at it (continuous, or through random
keys every ``key_interval_s``; ``synth.motion.camera_paths``)."""

from __future__ import annotations

import numpy as np

from synth.config import CameraPathConfig
from synth.motion.camera_paths import hemisphere_key_walk, hemisphere_walk
from synth.motion.cameras import CameraMotion, Region


def motion(tc: CameraPathConfig, fps: float, times: np.ndarray, sub_times: np.ndarray, rng: np.random.Generator,
           rng_meas: np.random.Generator) -> CameraMotion:
    walk = hemisphere_key_walk if tc.key_interval_s > 0 else hemisphere_walk
    return CameraMotion(walk(tc, len(times), fps, rng))


def depth_reach(tc: CameraPathConfig, region: Region) -> tuple[float, str]:
    corners, name = region()
    reach = float(np.linalg.norm(corners - np.asarray(tc.target, float), axis=1).max())
    return tc.radius + reach, f"camera radius {tc.radius:g} m + {reach:.2f} m to the far corner of {name}"
