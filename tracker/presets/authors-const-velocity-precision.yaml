# The authors' constant-velocity parameters, precision-oriented (paper, SynthHOPEDynamic; design notes section 7).
# Source: the paper's and its authors' code's parameter sets, converted to SI units (the design notes, section 7):
# as authors-const-velocity-recall with the tighter rotation threshold tau_r 9.37e-4 rad^3. Never tuned here.
method: factor_graph
motion: {model: constant_velocity, accel_noise_t: 0.1, accel_noise_r: 1.0}
association: {gate_t: 0.1, gate_r_deg: 10.0}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 5.0e-6, tau_r: 9.37e-4}
