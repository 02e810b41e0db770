# The paper's Panda tracking experiment: 20 s, a box on a DMP path, one 2 s full occlusion and a partial one.
# Every key: pandaloop/config.py. Run: pandaloop run panda_tracking --out DIR (make robot-demo)
seed: 1  # the demo's illustration; seed 0 is the estimator's gross-error case; seeds 0-9: results/robot.md
duration: 20.0
variants: [per_frame, per_frame_limited, tracker, ground_truth]
distractors: [Ketchup, Popcorn, Mustard]
tracker_preset: authors-const-velocity-recall  # with pandaloop/config.py's tracker settings: chosen on the training seeds (results/robot_training.md)
target:
  label: MacaroniAndCheese
  standoff: 0.35
  view_from: [-0.6, 0.0, 1.0]
occluder:
  distance: 0.15
  phases:
    - {start: 8.0, end: 10.0, cover: 1.0, slide_s: 0.3}
    - {start: 14.0, end: 15.5, cover: 0.5, slide_s: 0.3}
camera:
  width: 320
  height: 240
  fps: 30.0
  external_fps: 10.0
estimator:
  # the bundled CosyPose-like profile: view-tied errors, wrong outputs mostly on objects that show few pixels
  profile: cosypose
  rate_hz: 5.0
  latency: 0.15
