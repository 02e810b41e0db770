# SynthHOPEStaticNoisy: SynthHOPEStatic (same seed, scenes and camera paths) through an imperfect camera: RGB exposure / white-balance
# jitter and signal-dependent noise, RealSense-D435-like depth (sigma ~ z^2, disparity quantised, holes at depth
# edges and on dark surfaces); synth.camera_noise, docs/config.md 'scene.sensor'.
# SynthHOPEStatic, the paper's static dataset: HOPE objects resting on a table, a moving camera.
# 10 scenes x 351 frames at 30 fps, 640x480, D415 intrinsics;
# 5-10 HOPE objects per scene drawn with replacement, resting on the table; camera on a 0.5 m hemisphere walk
# through random keys every 10 frames (as the authors' Blender camera), steps of mean 32 deg (capped at 96): camera centre speed
# median ~0.58 m/s, p90 ~1.57 m/s, viewing direction ~2.2 deg per frame (the paper's 0.58, 1.56, 2.2; synth stats).
name: SynthHOPEStaticNoisy
split: test
scenes: 10
seed: 0
scene:
  frames: 351
  fps: 30
  objects:
    ids: all
    count: [5, 10]
    spacing: 0.04
  camera:
    intrinsics: {width: 640, height: 480, fx: 614.193, fy: 614.193, cx: 326.268, cy: 238.851}
    trajectory:
      kind: hemisphere
      radius: 0.5
      target: [0.0, 0.0, 0.0]
      elevation_deg: [25, 75]
      key_interval_s: 0.33333333   # 10 frames at 30 fps
      key_step_deg: 32.0
  sensor: {enabled: true}
