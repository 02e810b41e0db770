# Constant pose, precision-oriented.
method: factor_graph
motion: {model: constant_pose, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
graph: {horizon: 30, marginalize: true}
# tuned: precision-oriented rule on SynthHOPEStatic scenes [0, 1, 2] (tracker experiments)
output: {tau_t: 2.371e-10, tau_r: 4.217e-06}
