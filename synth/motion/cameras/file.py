"""``kind: file``: OpenCV camera poses ``T_wc`` (frames, 4, 4, metres) from an .npz/.h5 file (key ``T_wc``)."""

from __future__ import annotations

import numpy as np

from synth.config import CameraPathConfig
from synth.motion.cameras import CameraMotion, Region


def motion(tc: CameraPathConfig, fps: float, times: np.ndarray, sub_times: np.ndarray, rng: np.random.Generator,
           rng_meas: np.random.Generator) -> CameraMotion:
    from synth.plan import read_array_file

    T = read_array_file(tc.file, "T_wc").astype(np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < len(times):
        raise ValueError(f"{tc.file}: T_wc must be (frames >= {len(times)}, 4, 4)")
    return CameraMotion(T[:len(times)])


def depth_reach(tc: CameraPathConfig, region: Region) -> None:
    return None  # the poses are known only when the file is read: the render-time check covers them
