# const-velocity (precision), tuned on SynthHOPEDynamic with cosypose estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEDynamic (dataset seed 1) with cosypose estimates
# (measurement seed 0, cosypose_SynthHOPEDynamic-test.csv), tuning scenes [0, 1, 2] (per-frame recall 0.4371,
# precision 0.6699 there); rule precision-oriented (the highest precision with recall >= the per-frame recall): met.
# Values: preset authors-const-velocity-recall with motion variant [accel_noise_t=1, accel_noise_r=2] and the
# sweep's thresholds tau_t 4.22e-05 m^3, tau_r 0.1 rad^3, output from measurement 10 on (tuning recall 0.4392,
# precision 0.7146). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose_SynthHOPEDynamic_const-velocity-precision.yaml; the shipped preset
# const-velocity-precision is a copy of it (copied by hand after a run).
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
motion:
  model: constant_velocity
  accel_noise_t: 1.0
  accel_noise_r: 2.0
output:
  tau_t: 4.22e-05
  tau_r: 0.1
  min_meas: 10
