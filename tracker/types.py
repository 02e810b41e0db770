"""Input and output records of the tracker."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Detection:
    """One per-frame pose estimate from an off-the-shelf estimator.

    ``T_co``: 4x4 object pose in the camera frame (metres, OpenCV camera). ``n_px``: visible pixel count of the
    object in the image (drives the measurement covariance). ``score``: the estimator's confidence.
    """

    obj_id: int
    T_co: np.ndarray
    n_px: float
    score: float = 1.0


@dataclass(frozen=True)
class TrackState:
    """What ``Tracker.predict`` reports for one track at time ``t`` (seconds).

    ``T_wo``: 4x4 object pose in the world (metres). ``cov``: 6x6 covariance of the right perturbation
    ``T_wo * Exp(xi)``, ``xi = [omega; v]`` (rad, m) in the object frame. ``vol_t`` / ``vol_r``: sqrt(det) of the
    translation / rotation 3x3 blocks (m^3, rad^3). ``confident``: both volumes under the preset's thresholds.
    ``valid``: confident and not suppressed by a more confident track of the same label nearby (the output to
    use). ``score``: in (0, 1], larger is more confident (used for BOP ranking). ``t_last``: time of the last
    associated measurement; ``n_meas``: measurements associated so far. ``twist``: body twist ``[omega; v]``
    (rad/s, m/s), zero for the constant-pose model.
    """

    track_id: int
    obj_id: int
    t: float
    T_wo: np.ndarray
    cov: np.ndarray
    vol_t: float
    vol_r: float
    confident: bool
    valid: bool
    score: float
    t_last: float
    n_meas: int
    twist: np.ndarray
