# A custom scene: HOPE objects and a user mesh (a mug) on DMP paths, seen by a camera on a Franka Panda's flange.
# Three HOPE objects and the mug (a PLY in millimetres); randomised lights, table and background (for detector
# training).
name: CustomMug
scenes: 2
seed: 11
scene:
  frames: 90
  fps: 30
  objects:
    ids: [Ketchup, 17, Cookies]          # HOPE names or ids; the mesh below is added to the pool
    meshes:
      - {path: meshes/mug.ply, obj_id: 101, name: Mug, scale: 0.001}   # path relative to this file
    count: [3, 5]
    motion: dmp
    workspace: [[0.0, -0.15, 0.15], [0.25, 0.15, 0.45]]
    dmp: {position_scale: 0.08, rotation_scale: 0.1, max_speed: 0.15}
  camera:
    trajectory:
      kind: robot
      robot: {camera_position: [-0.3, 0.0, 0.85], look_at: [0.1, 0.0, 0.3], joint_noise: 0.001}
  blur: {fraction: 0.1, exposure_s: 0.015, subframes: 6}
  occluders: {count: 1, frame: world, half_size: [0.05, 0.01, 0.08], rgba: [0.8, 0.1, 0.1, 1.0]}
  lighting: {randomize: true, count: 3}
  textures: {randomize_table: true, randomize_background: true}
