# const-velocity (precision), tuned on SynthHOPEStatic with cosypose-misspecified estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEStatic (dataset seed 0) with cosypose-misspecified
# estimates (measurement seed 0, cosyposemis_SynthHOPEStatic-test.csv), tuning scenes [0, 1, 2] (per-frame recall
# 0.5750, precision 0.7342 there); rule precision-oriented (the highest precision with recall >= the per-frame
# recall): met. Values: preset authors-const-velocity-recall with motion variant [accel_noise_t=0.001,
# accel_noise_r=0.01] and the sweep's thresholds tau_t 1e-07 m^3, tau_r 0.000237 rad^3, output from measurement 10
# on (tuning recall 0.6371, precision 0.8423). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose-misspecified_SynthHOPEStatic_const-velocity-precision.yaml
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
motion:
  model: constant_velocity
  accel_noise_t: 0.001
  accel_noise_r: 0.01
output:
  tau_t: 1.0e-07
  tau_r: 0.000237
  min_meas: 10
