# const-velocity (recall), tuned on SynthHOPEDynamic with cosypose estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEDynamic (dataset seed 1) with cosypose estimates
# (measurement seed 0, cosypose_SynthHOPEDynamic-test.csv), tuning scenes [0, 1, 2] (per-frame recall 0.4459,
# precision 0.6676 there); rule recall-oriented (the highest recall with precision >= the per-frame precision): met.
# Values: preset authors-const-velocity-recall with motion variant [gate_r_deg=30] and the sweep's thresholds tau_t
# 5.62e-06 m^3, tau_r 0.00178 rad^3 (tuning recall 0.5896, precision 0.6681). Scored on scenes [3, 4, 5, 6, 7, 8,
# 9]: results/experiments.md.
# File: results/tuned/cosypose_SynthHOPEDynamic_const-velocity-recall.yaml; the shipped preset const-velocity-recall
# is a copy of it (copied by hand after a run).
# Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv
method: factor_graph
covariance:
  xy_a: 0.0026
  xy_b: 2.0e-05
  z_a: 0.022
  z_b: 1.5e-05
  rot_a: 0.14
  rot_b: 3.7e-05
  min_sigma_t: 0.0001
  min_sigma_r: 0.0001
  translation: decoupled
  pixel_dependent: true
  constant_n_px: 10000.0
  frame: cprime
camera:
  sigma_t: 0.0005
  sigma_r: 0.0005
motion:
  model: constant_velocity
  pose_noise_t: 1.0e-08
  pose_noise_r: 1.0e-07
  accel_noise_t: 0.1
  accel_noise_r: 1.0
  init_velocity_sigma_t: 0.5
  init_velocity_sigma_r: 2.0
  jerk_noise_t: 0.3
  jerk_noise_r: 3.0
  init_twist_rate_sigma_t: 1.0
  init_twist_rate_sigma_r: 3.0
  min_dt: 0.001
graph:
  horizon: 30
  marginalize: true
  reseed_every: 2000
  relinearize_threshold: 0.01
  relinearize_skip: 10
association:
  gate_t: 0.1
  gate_r_deg: 30.0
  assignment: hungarian
tracks:
  max_unseen_s: 1.0
  max_tracks: 500
  max_detections_per_frame: 200
  max_range: 20.0
output:
  tau_t: 5.62e-06
  tau_r: 0.00178
  suppress: true
  suppress_radius_scale: 1.0
  suppress_prefer: confidence
  hold_s: 0.0
  hold_min_meas: 5
