# const-velocity (precision), tuned on SynthHOPEStatic with cosypose estimates (python -m research).
# Source: `python -m research` (make experiments) on SynthHOPEStatic (dataset seed 0) with cosypose estimates
# (measurement seed 0, cosypose_SynthHOPEStatic-test.csv), tuning scenes [0, 1, 2] (per-frame recall 0.5774,
# precision 0.7315 there); rule precision-oriented (the highest precision with recall >= the per-frame recall): met.
# Values: preset authors-const-velocity-recall with motion variant [accel_noise_t=0.001, accel_noise_r=0.01] and the
# sweep's thresholds tau_t 1e-07 m^3, tau_r 0.000237 rad^3 (tuning recall 0.6867, precision 0.8222). Scored on
# scenes [3, 4, 5, 6, 7, 8, 9]: results/experiments.md.
# File: results/tuned/cosypose_SynthHOPEStatic_const-velocity-precision.yaml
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
  accel_noise_t: 0.001
  accel_noise_r: 0.01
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
  gate_r_deg: 10.0
  assignment: hungarian
tracks:
  max_unseen_s: 1.0
  max_tracks: 500
  max_detections_per_frame: 200
  max_range: 20.0
output:
  tau_t: 1.0e-07
  tau_r: 0.000237
  suppress: true
  suppress_radius_scale: 1.0
  suppress_prefer: confidence
  hold_s: 0.0
  hold_min_meas: 5
