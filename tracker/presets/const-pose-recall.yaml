# Constant pose, recall-oriented (the authors' SynthHOPEStatic parameters, SI units).
method: factor_graph
motion: {model: constant_pose, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
graph: {horizon: 30, marginalize: true}
# tuned: recall-oriented rule on SynthHOPEStatic scenes [0, 1, 2] (tracker experiments)
output: {tau_t: 1.000e-07, tau_r: 1.000e-01}
