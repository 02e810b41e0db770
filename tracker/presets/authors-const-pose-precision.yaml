# The authors' constant-pose parameters, precision-oriented (paper, SynthHOPEStatic; design notes section 7).
# Source: the paper's and its authors' code's parameter sets, converted to SI units (the design notes, section 7):
# as authors-const-pose-recall with the tighter rotation threshold tau_r 1.25e-5 rad^3. Never tuned here.
method: factor_graph
motion: {model: constant_pose, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
association: {gate_t: 0.1, gate_r_deg: 10.0}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 2.5e-5, tau_r: 1.25e-5}
