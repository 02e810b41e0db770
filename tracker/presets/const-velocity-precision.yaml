# Constant velocity, precision-oriented.
method: factor_graph
motion: {model: constant_velocity, accel_noise_t: 0.1, accel_noise_r: 1.0, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 5.0e-6, tau_r: 9.37e-4}
