# The authors' constant-velocity parameters, recall-oriented (paper, SynthHOPEDynamic; design notes section 7).
# Source: the paper's and its authors' code's parameter sets, converted to SI units (the design notes, section 7):
# velocity random-walk intensity (white-noise-on-acceleration PSD of the body twist) 0.1 m^2/s^3 and 1 rad^2/s^3
# (twist covariance grows by accel_noise * dt, the pose by accel_noise * dt^3 / 3: GTSAM's WNOA prior);
# output thresholds tau_t 5e-6 m^3, tau_r 1.87e-3 rad^3; gates 100 mm / 10 deg; horizon 30, marginalised.
# Never tuned here: `tracker experiments` starts its tuning from these values.
motion:
  model: constant_velocity
output:
  tau_t: 5.0e-06
  tau_r: 0.00187
