# The authors' constant-velocity parameters, precision-oriented (paper, SynthHOPEDynamic; design notes section 7).
# Source: the paper's and its authors' code's parameter sets, converted to SI units (the design notes, section 7):
# as authors-const-velocity-recall with the tighter rotation threshold tau_r 9.37e-4 rad^3. Never tuned here.
motion:
  model: constant_velocity
output:
  tau_t: 5.0e-06
  tau_r: 0.000937
