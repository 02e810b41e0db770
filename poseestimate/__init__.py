"""Per-frame 6D pose estimation from a dataset's RGB images with no network weights (``estimate``): SIFT features of
template views rendered by the project's renderer, PnP-RANSAC, render-and-compare refinement. Writes the BOP
results CSV + sidecar that ``synth measure`` writes, so the tracker and the evaluator read it unchanged."""

# What other packages may import from this one: the estimators and their templates
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("poseestimate.rgb", "poseestimate.rgbd", "poseestimate.templates")
