# short-horizon, tuned on SynthHOPEDynamic with cosypose-misspecified estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEDynamic (dataset seed 1) with cosypose-misspecified
# estimates (measurement seed 0, cosyposemis_SynthHOPEDynamic-test.csv), tuning scenes [0, 1, 2] (per-frame recall
# 0.4472, precision 0.6853 there); rule recall-oriented (the highest recall with precision >= the per-frame
# precision): met. Window: 3 states, older ones forgotten (not marginalised), a track unseen for 0.1 s dropped
# (research.protocol.SHORT_HORIZON). Values: preset authors-const-velocity-recall with motion variant
# [gate_r_deg=30] and the sweep's thresholds tau_t 4.22e-05 m^3, tau_r 0.0133 rad^3, output from measurement 5 on
# (tuning recall 0.4159, precision 0.6937). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose-misspecified_SynthHOPEDynamic_short-horizon.yaml
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
motion:
  model: constant_velocity
graph:
  horizon: 3
  marginalize: false
association:
  gate_r_deg: 30.0
tracks:
  max_unseen_s: 0.1
output:
  tau_t: 4.22e-05
  tau_r: 0.0133
  min_meas: 5
