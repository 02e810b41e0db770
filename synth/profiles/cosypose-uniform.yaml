# A CosyPose-like estimator whose wrong outputs come at every object size alike (no size model): otherwise the
# bundled `cosypose` profile's errors that follow the VIEW. Kept unchanged so that results made with it can be
# reproduced (the same CSV bytes). Real CosyPose is wrong mostly on objects that show few pixels (the `cosypose`
# profile, results/calibration.md). Every key is documented in synth/measure/profile.py and docs/measurements.md.
# Units: m, rad, s, px, deg for *_deg; sigma(n_px) = scale * a * exp(-b n_px), errors in C'.
method: cosypose
description: CosyPose-like RGB estimator calibrated on SynthHOPEStatic / SynthHOPEDynamic
detection:
  p_max: 0.76
  visib_mid: 0.3
  visib_width: 0.08
  px_mid: 500.0
  px_width: 0.45
  truncation_penalty: 0.5
  blur_factor: 0.6
  speed_px_scale: 200.0
  correlation: 0.8
noise:
  xy: {a: 2.6e-3, b: 2.0e-5, scale: 0.72, min: 0.0}
  z: {a: 2.2e-2, b: 1.5e-5, scale: 0.34, min: 0.0}
  rot: {a: 0.14, b: 3.7e-5, scale: 0.95, min: 0.0}
  blur_scale: 1.1
gross:
  flip: {fraction: 0.06}
  depth: {fraction: 0.04}
  confusion: {fraction: 0.05}
  depth_sigma: 0.15
  depth_min: 0.25
  flip_min_deg: 60.0
  occlusion_boost: 1.0
  blur_boost: 0.5
false_positives:
  wrong_label: {fraction: 0.025}
  near_sigma: 0.02
  spurious_rate: 0.15
  spurious_depth: [0.3, 1.2]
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
