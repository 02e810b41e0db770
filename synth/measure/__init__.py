"""Simulated per-frame pose measurements (a CosyPose-like estimator) from a dataset's ground truth.

``load_profile`` reads an estimator profile (``synth/profiles/*.yaml``), ``measure_dataset`` writes a BOP
results CSV plus its sidecar (docs/formats.md)."""

from synth.measure.dataset import MeasureReport, measure_dataset, sidecar_path
from synth.measure.profile import Profile, load_profile, profile_names

__all__ = ["MeasureReport", "Profile", "load_profile", "measure_dataset", "profile_names", "sidecar_path"]
