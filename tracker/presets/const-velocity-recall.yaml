# Constant velocity, recall-oriented (the authors' SynthHOPEDynamic parameters: velocity drift 0.1 m^2/s^3, 1 rad^2/s^3).
method: factor_graph
motion: {model: constant_velocity, accel_noise_t: 0.1, accel_noise_r: 1.0, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 5.0e-6, tau_r: 1.87e-3}
