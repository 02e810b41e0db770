# The authors' constant-pose parameters, recall-oriented (paper, SynthHOPEStatic; design notes section 7).
# Source: the paper's and its authors' code's parameter sets, converted to SI units (the design notes, section 7):
# pose random walk 1e-8 m^2/s, 1e-7 rad^2/s; output thresholds tau_t 2.5e-5 m^3, tau_r 1.2e-4 rad^3;
# association gates 100 mm / 10 deg; horizon 30 frames (1 s), marginalised. Never tuned here: `tracker
# experiments` starts its tuning from these values.
{}
