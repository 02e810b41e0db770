# const-pose (precision), tuned on SynthHOPEStatic with cosypose estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEStatic (dataset seed 0) with cosypose estimates
# (measurement seed 0, cosypose_SynthHOPEStatic-test.csv), tuning scenes [0, 1, 2] (per-frame recall 0.5664,
# precision 0.7232 there); rule precision-oriented (the highest precision with recall >= the per-frame recall): met.
# Values: preset authors-const-pose-recall with motion variant [gate_r_deg=20] and the sweep's thresholds tau_t
# 2.37e-10 m^3, tau_r 4.22e-06 rad^3, output from measurement 1 on (tuning recall 0.7161, precision 0.9364). Scored
# on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose_SynthHOPEStatic_const-pose-precision.yaml; the shipped preset const-pose-precision is
# a copy of it (copied by hand after a run).
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
association:
  gate_r_deg: 20.0
output:
  tau_t: 2.37e-10
  tau_r: 4.22e-06
