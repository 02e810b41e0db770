# A CosyPose-like estimator whose errors the tracker's covariance model does NOT describe: translation errors in
# the camera frame (not C'), Student-t with 3 degrees of freedom (heavy tails), sigma a power law in n_px (not
# a * exp(-b n_px)). Otherwise the bundled `cosypose` profile (view process, gross errors and false positives on
# objects that show few pixels), with
# the sigma scales calibrated to the same per-frame recall / precision on SynthHOPEStatic and SynthHOPEDynamic
# (results/calibration.md). Keys: synth/measure/profile.py, docs/measurements.md.
method: cosyposemis
description: CosyPose-like estimator whose errors the tracker does not model (camera frame, Student-t, power-law sigma)
detection:
  p_max: 0.78
  visib_mid: 0.3
  visib_width: 0.08
  px_mid: 500.0
  px_width: 0.45
  truncation_penalty: 0.5
  blur_factor: 0.6
  speed_px_scale: 200.0
  correlation: 0.8
noise:
  frame: camera
  tail_dof: 3.0
  xy: {a: 2.6e-3, scale: 1.05, min: 0.0, form: power, px_ref: 2000.0, power: 0.25}
  z: {a: 2.2e-2, scale: 0.49, min: 0.0, form: power, px_ref: 2000.0, power: 0.25}
  rot: {a: 0.14, scale: 1.14, min: 0.0, form: power, px_ref: 2000.0, power: 0.25}
  blur_scale: 1.1
gross:
  flip: {fraction: 0.6}
  depth: {fraction: 0.14}
  confusion: {fraction: 0.08}
  depth_sigma: 0.15
  depth_min: 0.25
  flip_min_deg: 60.0
  occlusion_boost: 1.0
  blur_boost: 0.5
false_positives:
  wrong_label: {fraction: 0.045}
  near_sigma: 0.02
  spurious_rate: 0.025
  spurious_depth: [0.6, 2.0]
# Errors, gross errors and wrong labels follow the view (docs/measurements.md, synth/measure/viewfield.py):
# per error axis the change (deg) of the viewing direction (view_deg) and in-plane (roll_deg) for 1/e correlation,
# the share of per-frame noise (iid) and the kernel smoothness (nu). noise.correlation and mean_frames are unused.
temporal:
  process: view
  view_deg: 0.0
  view:
    features: 128
    x: {view_deg: 60.0, roll_deg: 120.0, iid: 0.01, nu: 1.5}
    y: {view_deg: 8.0, roll_deg: 8.0, iid: 0.01, nu: 2.5}
    z: {view_deg: 16.0, roll_deg: 32.0, iid: 0.01, nu: 1.0}
    rot: {view_deg: 100.0, roll_deg: 71.0, iid: 0.01, nu: 0.6}
    gross: {view_deg: 20.0, roll_deg: 40.0, iid: 0.05}
    wrong_label: {view_deg: 20.0, roll_deg: 40.0, iid: 0.05}
# wrong outputs on objects that show few pixels, as the bundled `cosypose` profile (its comments say why)
size:
  enabled: true
  px_mid: 0.6
  relative: true
  width: 0.2
  floor: 0.03
  reference_px: 7500.0
score:
  bias: 2.0
  visib_gain: 2.0
  error_gain: 0.3
  gross_penalty: 1.0
  fp_penalty: 1.5
  noise: 1.0
timing:
  base_s: 0.05
  per_detection_s: 0.004
