# const-velocity (precision), tuned on SynthHOPEDynamic with cosypose-misspecified estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEDynamic (dataset seed 1) with cosypose-misspecified
# estimates (measurement seed 0, cosyposemis_SynthHOPEDynamic-test.csv), tuning scenes [0, 1, 2] (per-frame recall
# 0.4472, precision 0.6853 there); rule precision-oriented (the highest precision with recall >= the per-frame
# recall): met. Values: preset authors-const-velocity-recall with motion variant [accel_noise_t=1, accel_noise_r=2]
# and the sweep's thresholds tau_t 4.22e-05 m^3, tau_r 0.00178 rad^3, output from measurement 10 on (tuning recall
# 0.4496, precision 0.7384). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose-misspecified_SynthHOPEDynamic_const-velocity-precision.yaml
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
motion:
  model: constant_velocity
  accel_noise_t: 1.0
  accel_noise_r: 2.0
output:
  tau_t: 4.22e-05
  tau_r: 0.00178
  min_meas: 10
