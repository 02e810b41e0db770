# SynthHOPEStatic (the paper's static dataset): 10 scenes x 351 frames at 30 fps, 640x480, D415 intrinsics;
# 5-10 HOPE objects per scene drawn with replacement, resting on the table; camera on a 0.5 m hemisphere walk.
name: SynthHOPEStatic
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
