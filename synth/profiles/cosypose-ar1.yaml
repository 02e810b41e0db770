# A CosyPose-like profile kept unchanged so that results made with it can be reproduced (the same CSV bytes):
# errors persist over FRAMES (AR(1) 0.9, Markov gross states), unlike real
# CosyPose's, which follow the view (the bundled `cosypose` profile). Calibrated on the first SynthHOPE datasets
# (camera orbit, not the paper's motion). Every key is documented in synth/measure/profile.py and
# docs/measurements.md. Units: m, rad, s, px; sigma(n_px) = scale * a * exp(-b n_px).
method: cosypose
description: CosyPose-like RGB estimator calibrated on SynthHOPEStatic / SynthHOPEDynamic
detection:
  p_max: 0.8
  visib_mid: 0.3
  visib_width: 0.08
  px_mid: 500.0
  px_width: 0.45
  truncation_penalty: 0.5
  blur_factor: 0.6
  speed_px_scale: 200.0
  correlation: 0.8
noise:
  xy: {a: 2.6e-3, b: 2.0e-5, scale: 0.7, min: 0.0}
  z: {a: 2.2e-2, b: 1.5e-5, scale: 0.7, min: 0.0}
  rot: {a: 0.14, b: 3.7e-5, scale: 0.7, min: 0.0}
  correlation: 0.9
  blur_scale: 1.5
gross:
  flip: {fraction: 0.05, mean_frames: 15.0}
  depth: {fraction: 0.03, mean_frames: 10.0}
  confusion: {fraction: 0.05, mean_frames: 10.0}
  depth_sigma: 0.15
  flip_min_deg: 60.0
  occlusion_boost: 1.0
  blur_boost: 1.0
false_positives:
  wrong_label: {fraction: 0.025, mean_frames: 8.0}
  near_sigma: 0.02
  spurious_rate: 0.1
  spurious_depth: [0.3, 1.2]
# Errors persist in frames only (view_deg 0). view_deg > 0 also decorrelates them as the object turns relative
# to the line of sight (results/experiments.md has what that changes on SynthHOPEDynamic).
temporal:
  process: frame
  view_deg: 0.0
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
