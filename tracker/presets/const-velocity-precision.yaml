# Constant velocity, precision-oriented. Motion parameters as const-velocity-recall (velocity random-walk
# intensity 0.1 m^2/s^3, 1 rad^2/s^3, WNOA prior on the body twist); a tighter rotation confidence gate.
method: factor_graph
motion: {model: constant_velocity, accel_noise_t: 0.1, accel_noise_r: 1.0}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 5.0e-6, tau_r: 9.37e-4}
