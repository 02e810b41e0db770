# The SynthHOPEStatic front's point nearest recall 0.80 (held-out scenes 3-9): tracker/presets/const-pose-recall.yaml
# with the output thresholds of that point and same-label tracks on one line of sight suppressed (the oracle's
# static candidate; results/authors_oracle.md). Read off the held-out front, not tuned: for the diagnostics in
# results/authors_oracle_findings.md only.
# Use: tracker run DATASET --detections CSV --preset const-pose-recall --config THIS_FILE --out OUT.csv
output:
  tau_t: 6.81e-09
  tau_r: 0.000121
  min_meas: 0
  suppress_line_of_sight: 0.5
