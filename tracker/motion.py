"""The conditioning floor of the process noise that the motion models share (the models: :mod:`tracker.motion_models`).

Tangent order ``[omega; v]`` (GTSAM); twists are body-frame: ``T(t + dt) = T(t) @ se3_exp(twist * dt)``.
"""

from __future__ import annotations

import numpy as np

# The stiff-constraint trap of docs/reference-facts.md section 7, measured: GTSAM's Cholesky (iSAM2 and batch)
# declares the system indeterminant once a motion factor's information exceeds that of the state it links by
# about 5e7 (a two-state chain passes at a ratio of 3e7 and fails at 1e8). Process noise that scales with dt goes
# to ~0 for tiny dt (constant pose 1e-8 m^2/s x 1 ms = 1e-11 next to measurement variances of 1e-4 and more), and a far
# object has a large camera-induced variance, so a valid 1 kHz or far-away stream crossed that line. The motion
# covariance is therefore floored at the linked state's largest variance / MAX_MOTION_STIFFNESS, per block
# (rotation, translation): 5x inside the failure line, and never binding at 30 Hz with the shipped presets
# (ratio <= 6e6 there, so 30 Hz results are unchanged). The floor loosens the motion model only while the state
# is less certain than that; it relaxes by itself as the track's marginal tightens.
MAX_MOTION_STIFFNESS = 1.0e7


def floor_blocks(var: np.ndarray, ref_cov: np.ndarray, scale: float, max_stiffness: float) -> tuple[np.ndarray, bool]:
    """(6,) variances ``[r x3, t x3]`` with ``var * scale`` floored per block at λmax(ref block) / max_stiffness;
    returns the floored (6,) ``var`` and whether the floor bound. The trace bounds λmax from above: the
    eigenvalues are computed only when the floor might bind (a few microseconds otherwise)."""
    ref = np.asarray(ref_cov, dtype=np.float64)
    diag = ref.diagonal().tolist()
    var_list = var.tolist()
    out = var
    bound = False
    for i in (0, 3):
        have = min(var_list[i:i + 3]) * scale
        if (diag[i] + diag[i + 1] + diag[i + 2]) <= have * max_stiffness:  # lambda_max <= trace: cannot bind
            continue
        need = float(np.linalg.eigvalsh(ref[i:i + 3, i:i + 3])[-1]) / max_stiffness
        if have < need:
            if not bound:
                out = np.array(var, dtype=np.float64)
            out[i:i + 3] = np.maximum(out[i:i + 3], need / scale)
            bound = True
    return out, bound


class BlockFloor:
    """:func:`floor_blocks` for one fixed ``var`` (6,) and ``max_stiffness``, for a motion model's factor on
    every update: the same results, with the per-block minima of ``var`` taken once."""

    def __init__(self, var: np.ndarray, max_stiffness: float):
        self.var = var
        self.max_stiffness = max_stiffness
        v = var.tolist()
        self._min_r, self._min_t = min(v[0:3]), min(v[3:6])

    def __call__(self, ref_cov: np.ndarray, scale: float) -> tuple[np.ndarray, bool]:
        d = np.asarray(ref_cov, dtype=np.float64).diagonal().tolist()
        # floor_blocks' test that the floor cannot bind, both blocks at once (the same arithmetic)
        if (d[0] + d[1] + d[2]) <= self._min_r * scale * self.max_stiffness and \
                (d[3] + d[4] + d[5]) <= self._min_t * scale * self.max_stiffness:
            return self.var, False
        return floor_blocks(self.var, ref_cov, scale, self.max_stiffness)
