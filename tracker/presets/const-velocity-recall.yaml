# Constant velocity, recall-oriented (the authors' SynthHOPEDynamic parameters, SI units).
# accel_noise_t / accel_noise_r: velocity random-walk intensity (white-noise-on-acceleration PSD) of the body
# twist, 0.1 m^2/s^3 and 1 rad^2/s^3: the twist covariance grows by accel_noise * dt, the pose by
# accel_noise * dt^3 / 3 (GTSAM's WNOA motion prior). pose_noise_* is not used by constant velocity.
method: factor_graph
motion: {model: constant_velocity, accel_noise_t: 0.1, accel_noise_r: 1.0}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 5.0e-6, tau_r: 1.87e-3}
