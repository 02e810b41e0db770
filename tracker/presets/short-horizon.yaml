# short-horizon, tuned on SynthHOPEStatic with cosypose estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEStatic (dataset seed 0) with cosypose estimates
# (measurement seed 0, cosypose_SynthHOPEStatic-test.csv), tuning scenes [0, 1, 2] (per-frame recall 0.5664,
# precision 0.7232 there); rule recall-oriented (the highest recall with precision >= the per-frame precision): met.
# Window: 3 states, older ones forgotten (not marginalised), a track unseen for 0.1 s dropped
# (research.protocol.SHORT_HORIZON). Values: preset authors-const-pose-recall with motion variant [gate_r_deg=20]
# and the sweep's thresholds tau_t 1e-07 m^3, tau_r 0.1 rad^3, output from measurement 1 on (tuning recall 0.6772,
# precision 0.7404). Scored on scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose_SynthHOPEStatic_short-horizon.yaml; the shipped preset short-horizon is a copy of it
# (copied by hand after a run).
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
graph:
  horizon: 3
  marginalize: false
association:
  gate_r_deg: 20.0
tracks:
  max_unseen_s: 0.1
output:
  tau_t: 1.0e-07
  tau_r: 0.1
