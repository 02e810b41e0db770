# SynthHOPEDynamicNoisy: SynthHOPEDynamic (same seed, scenes and camera paths) through an imperfect camera: RGB exposure / white-balance
# jitter and signal-dependent noise, RealSense-D435-like depth (sigma ~ z^2, disparity quantised, holes at depth
# edges and on dark surfaces); synth.camera_noise, docs/config.md 'scene.sensor'.
# SynthHOPEDynamic, the paper's dynamic dataset: HOPE objects on DMP paths, a moving camera, blur, an occluder.
# 10 scenes x 351 frames at 30 fps, 640x480, D415 intrinsics;
# 5-10 HOPE objects per scene on Cartesian DMP paths as the authors' generator made them: waypoints uniform in
# [-0.25, 0.25]^2 x [0.3, 0.8] m (their [-1, 1]^3 x 0.25 lifted 0.55 m) with uniformly random orientations,
# 10 bases, alpha 25, beta 6.25, weights uniform in +-500 (x 0.25 m for position, unscaled for rotation), one
# segment per 200 frames (6.67 s: their 201 DMP samples keyed one per frame), so a scene covers 1.75 segments.
# Unlike theirs, the paper's random start/goal velocities are honoured (up to 0.05 m/s and 0.2 rad/s, sized so the
# speeds still match) and the waypoints are C2 (blend 0.2). Measured (synth stats, results/motion.md): object speed
# and angular speed within a few % of the authors' generator (0.063 / 0.149 / 0.250 m/s, 0.27 / 0.79 / 1.42 rad/s).
# Camera on a 1.0 m hemisphere walk looking at a point 0.5 m above the table (median 0.17 m/s, as theirs);
# motion blur on 20 % of the frames (8 sub-frames); a black box in front of the camera for a random 1-3 s interval.
name: SynthHOPEDynamicNoisy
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
    workspace: [[-0.25, -0.25, 0.3], [0.25, 0.25, 0.8]]
    dmp: {n_basis: 10, alpha: 25.0, beta: 6.25, segment_s: 6.666666666666667, weight_scale: 500.0,
          position_scale: 0.25, rotation_scale: 1.0, max_speed: 0.05, max_angular_speed: 0.2, margin: 0.15,
          max_waypoint_rotation_deg: 180.0, blend: 0.2}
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
  sensor: {enabled: true}
