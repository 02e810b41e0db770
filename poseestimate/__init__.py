"""Per-frame 6D pose estimation from a dataset's RGB images with no network weights (``estimate``): SIFT features of
template views rendered by the project's renderer, PnP-RANSAC, render-and-compare refinement. Writes the BOP
results CSV + sidecar that ``synth measure`` writes, so the tracker and the evaluator read it unchanged."""
