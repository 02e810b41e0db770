# SynthHOPEDynamic (the paper's dynamic dataset): 10 scenes x 351 frames at 30 fps, 640x480, D415 intrinsics;
# 5-10 HOPE objects per scene on Cartesian DMP paths between random SE(3) waypoints (10 bases, alpha 25,
# beta 6.25, 1 s segments, weights +-500 scaled by 0.25) in a box 0.3-0.7 m above the table; camera on a 1.0 m
# hemisphere walk looking at a point 0.5 m above the table; motion blur on 20 % of the frames (8 sub-frames);
# a black box in front of the camera over the frame centre for a random 1-3 s interval.
name: SynthHOPEDynamic
split: test
scenes: 10
seed: 1
scene:
  frames: 351
  fps: 30
  objects:
    ids: all
    count: [5, 10]
    motion: dmp
    workspace: [[-0.2, -0.2, 0.3], [0.2, 0.2, 0.7]]
    # Waypoint orientations: each a random rotation of at most 60 deg from the previous one. Independent
    # uniformly random orientations (max_waypoint_rotation_deg: 180) make the objects tumble at 4.2 rad/s RMS
    # (p90 8 rad/s, 8 deg per frame at 30 fps) because the DMP (alpha 25) turns within a fraction of each 1 s
    # segment; 60 deg gives 1.7 rad/s RMS (p90 2.9 rad/s). Measured over 6 x 351 frames (synth/motion).
    dmp: {n_basis: 10, alpha: 25.0, beta: 6.25, segment_s: 1.0, weight_scale: 500.0, position_scale: 0.25,
          max_waypoint_rotation_deg: 60.0}
  camera:
    intrinsics: {width: 640, height: 480, fx: 614.193, fy: 614.193, cx: 326.268, cy: 238.851}
    trajectory:
      kind: hemisphere
      radius: 1.0
      target: [0.0, 0.0, 0.5]
      elevation_deg: [10, 50]
      measured_noise: {sigma_t: 0.001, sigma_r_deg: 0.1}
  blur: {fraction: 0.2, exposure_s: 0.02, subframes: 8}
  occluders:
    count: 1
    frame: camera
    half_size: [0.04, 0.03, 0.005]
    distance: 0.3
    duration_s: [1.0, 3.0]
