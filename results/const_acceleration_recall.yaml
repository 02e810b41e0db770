# const-acceleration (recall): tracker/presets/const-velocity-recall.yaml (its values, header comments dropped)
# with motion.model switched to constant_acceleration; the jerk noise and twist-rate prior are the defaults
# (tracker.config.MotionConfig). Not tuned. See results/const_acceleration.md.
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
  model: constant_acceleration
  pose_noise_t: 1.0e-08
  pose_noise_r: 1.0e-07
  accel_noise_t: 0.1
  accel_noise_r: 1.0
  init_velocity_sigma_t: 0.5
  init_velocity_sigma_r: 2.0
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
