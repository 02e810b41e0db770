# CosyPose-like per-frame estimator (default profile of `synth measure`). Every key is documented in
# synth/measure/profile.py and docs/measurements.md. Units: m, rad, s, px, deg for *_deg; sigma(n_px) = scale * a *
# exp(-b n_px), errors in C': the tracker's covariance model. Errors follow the VIEW, as real CosyPose's do
# (temporal.process: view), and its wrong outputs come on objects that show few pixels, as real CosyPose's do
# (size). Calibrated (results/calibration.md) so that on SynthHOPEStatic `synth measure-report` gives real
# CosyPose's persistence figures (correlation versus view change, lag autocorrelations, scatter), `synth
# wrong-report` on both datasets real CosyPose's concentration of wrong outputs on the smallest objects and its
# hallucination rate, and the evaluator (visib >= 0.05, all frames, vsd/mssd/mspd) the paper's CosyPose recall /
# precision on SynthHOPEStatic and SynthHOPEDynamic.
method: cosypose
description: CosyPose-like RGB estimator calibrated on SynthHOPEStatic / SynthHOPEDynamic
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
  xy: {a: 2.6e-3, b: 2.0e-5, scale: 0.72, min: 0.0}
  z: {a: 2.2e-2, b: 1.5e-5, scale: 0.34, min: 0.0}
  rot: {a: 0.14, b: 3.7e-5, scale: 0.95, min: 0.0}
  blur_scale: 1.1
gross:
  # rates of the smallest objects: the size model below scales them down to size.floor x for large ones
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
# Where wrong outputs come: gross-error and wrong-label rates x m(n) = floor + (1 - floor) sigmoid(-(ln n - ln
# (px_mid x pixel scale)) / width), n the visible pixel count, the pixel scale the dataset's median visible pixel
# count. Real CosyPose's static stream (`synth wrong-report` on `python -m research.real_streams`'s conversion):
# wrong rate 0.8 below 1500 px, 0.2-0.3 at 2500-4000, 0.02-0.06 above 4000, median 7500 px; relative, because a
# fixed pixel threshold would leave SynthHOPEDynamic (median 2100 px) wrong at every size (results/calibration.md).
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
