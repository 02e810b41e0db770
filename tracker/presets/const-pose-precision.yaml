# Constant pose, precision-oriented.
method: factor_graph
motion: {model: constant_pose, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 2.5e-5, tau_r: 1.25e-5}
