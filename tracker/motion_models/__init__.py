"""Motion models behind one interface (:class:`~tracker.motion_models.base.MotionModel`), by config name.

A new model: one file with a ``MotionModel`` subclass and one line in :data:`MOTION_MODELS`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from tracker.motion_models.base import MotionModel, MotionState, cov_name
from tracker.motion_models.const_acceleration import ConstantAcceleration
from tracker.motion_models.const_pose import ConstantPose
from tracker.motion_models.const_velocity import ConstantVelocity

if TYPE_CHECKING:
    from tracker.config import MotionConfig

MOTION_MODELS: dict[str, type[MotionModel]] = {
    ConstantPose.name: ConstantPose,
    ConstantVelocity.name: ConstantVelocity,
    ConstantAcceleration.name: ConstantAcceleration,
}

__all__ = ["MOTION_MODELS", "MotionModel", "MotionState", "cov_name", "motion_model"]


@lru_cache(maxsize=64)
def motion_model(cfg: MotionConfig) -> MotionModel:
    """The model named by ``cfg.model`` (``cfg`` is frozen: one instance per config, cached)."""
    try:
        cls = MOTION_MODELS[cfg.model]
    except KeyError:
        raise ValueError(f"unknown motion model {cfg.model!r}; one of {', '.join(MOTION_MODELS)}") from None
    return cls(cfg)
