# The authors' constant-pose parameters, precision-oriented (paper, SynthHOPEStatic; design notes section 7).
# Source: the paper's and its authors' code's parameter sets, converted to SI units (the design notes, section 7):
# as authors-const-pose-recall with the tighter rotation threshold tau_r 1.25e-5 rad^3. Never tuned here.
output:
  tau_r: 1.25e-05
