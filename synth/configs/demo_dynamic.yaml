# The README demo: two short dynamic scenes (DMP motion, blur, occluder) at full resolution.
name: DemoDynamic
scenes: 2
seed: 8
scene:
  frames: 60
  objects:
    count: [5, 7]
    motion: dmp
  camera:
    trajectory: {kind: hemisphere, radius: 1.0, target: [0.0, 0.0, 0.5], elevation_deg: [10, 50],
                 measured_noise: {sigma_t: 0.001, sigma_r_deg: 0.1}}
  blur: {fraction: 0.2, exposure_s: 0.02, subframes: 8}
  occluders: {count: 1, duration_s: [0.5, 1.0]}
