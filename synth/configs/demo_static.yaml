# The README demo: two short static scenes at full resolution.
name: DemoStatic
scenes: 2
seed: 7
scene:
  frames: 60
  objects:
    count: [5, 7]
