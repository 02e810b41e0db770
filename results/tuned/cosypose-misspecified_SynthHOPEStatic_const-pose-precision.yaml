# const-pose (precision), tuned on SynthHOPEStatic with cosypose-misspecified estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEStatic (dataset seed 0) with cosypose-misspecified
# estimates (measurement seed 0, cosyposemis_SynthHOPEStatic-test.csv), tuning scenes [0, 1, 2] (per-frame recall
# 0.5750, precision 0.7342 there); rule precision-oriented (the highest precision with recall >= the per-frame
# recall): met. Values: preset authors-const-pose-recall with motion variant [gate_r_deg=20] and the sweep's
# thresholds tau_t 2.37e-10 m^3, tau_r 4.22e-06 rad^3, output from measurement 10 on (tuning recall 0.7143,
# precision 0.9456). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose-misspecified_SynthHOPEStatic_const-pose-precision.yaml
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
association:
  gate_r_deg: 20.0
output:
  tau_t: 2.37e-10
  tau_r: 4.22e-06
  min_meas: 10
