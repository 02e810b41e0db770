"""The argument contract of ``update`` and ``predict`` (``Tracker`` and ``RealtimeTracker``), numpy only.

Two kinds of bad input get two behaviours:

* a programmer error, an argument of the wrong kind, raises ``TypeError`` naming the argument, before any state
  changes: ``t`` not a real number (a string, None), ``T_wc`` not an array of numbers (None, ragged), or
  ``detections`` neither None, one detection, nor an iterable of detections (a string, a mapping, a number);
* bad data, a value of the right kind that cannot be used, never raises: ``update`` skips the frame (``t``
  NaN, infinite, negative or not increasing; ``T_wc`` not a finite 4x4 rigid transform) or the detection (a
  field missing, a NaN or non-rotation pose, an unknown id, ...) and counts it in ``stats`` with a warning.

``predict`` is the exception for time: ``predict(t)`` with a non-finite ``t`` raises ``ValueError``, because
there is no state to skip and extrapolating to NaN would return tracks that look valid.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from tracker.types import Detection


def _real(value: object, what: str) -> float:
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{what} must be a real number (seconds), got {type(value).__name__} {value!r}")
    try:
        return float(value)  # numpy scalars and 0-d arrays too
    except OverflowError:  # an int beyond float range: a real number, so bad data (infinite), not a wrong kind
        return math.inf if value > 0 else -math.inf
    except (TypeError, ValueError):
        raise TypeError(f"{what} must be a real number (seconds), got {type(value).__name__}") from None


def update_time(t: object) -> float:
    """``t`` as a float (NaN and infinities pass: they are bad data, counted by ``update``); raises
    ``TypeError`` when ``t`` is not a real number."""
    return _real(t, "update: t")


def predict_time(t: object) -> float:
    """``t`` as a finite float; raises ``TypeError`` when it is not a real number, ``ValueError`` when it is
    NaN or infinite."""
    t = _real(t, "predict: t")
    if not math.isfinite(t):
        raise ValueError(f"predict: t must be finite (seconds), got {t}")
    return t


def camera_array(T_wc: object) -> np.ndarray:
    """``T_wc`` as a float64 array (its shape and values are checked by ``update``, as data); raises
    ``TypeError`` when it is None or not an array of numbers."""
    if T_wc is None or isinstance(T_wc, (str, bytes)):
        raise TypeError(f"update: T_wc must be a 4x4 array (camera pose in the world, m), got "
                        f"{type(T_wc).__name__}")
    try:
        return np.asarray(T_wc, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise TypeError(f"update: T_wc must be a 4x4 array of numbers, got {type(T_wc).__name__}") from None


def detection_list(detections: object) -> list:
    """The frame's detections as a list: None gives [], one ``Detection`` (or any object with a ``T_co``
    attribute) a list of one, an iterable its items (each checked by ``update``, as data). Raises
    ``TypeError`` for a string, a mapping or a non-iterable."""
    if detections is None:
        return []
    if isinstance(detections, Detection) or hasattr(detections, "T_co"):
        return [detections]
    if isinstance(detections, (str, bytes, Mapping)) or not isinstance(detections, Iterable):
        raise TypeError("update: detections must be a Detection, a list of Detection or None, got "
                        f"{type(detections).__name__}")
    return list(detections)


def update_args(t: object, T_wc: object, detections: object) -> tuple[float, np.ndarray, list]:
    """``(t, T_wc, detections)`` normalised for ``update`` (see the module docstring); raises ``TypeError``
    for a programmer error and nothing else."""
    return update_time(t), camera_array(T_wc), detection_list(detections)
