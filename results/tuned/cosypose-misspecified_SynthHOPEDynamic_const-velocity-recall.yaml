# const-velocity (recall), tuned on SynthHOPEDynamic with cosypose-misspecified estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEDynamic (dataset seed 1) with cosypose-misspecified
# estimates (measurement seed 0, cosyposemis_SynthHOPEDynamic-test.csv), tuning scenes [0, 1, 2] (per-frame recall
# 0.4472, precision 0.6853 there); rule recall-oriented (the highest recall with precision >= the per-frame
# precision): met. Values: preset authors-const-velocity-recall with motion variant [gate_r_deg=30] and the sweep's
# thresholds tau_t 0.000316 m^3, tau_r 0.00178 rad^3, output from measurement 5 on (tuning recall 0.5719, precision
# 0.6893). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose-misspecified_SynthHOPEDynamic_const-velocity-recall.yaml
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
motion:
  model: constant_velocity
association:
  gate_r_deg: 30.0
output:
  tau_t: 0.000316
  tau_r: 0.00178
  min_meas: 5
