# Constant pose, recall-oriented (the authors' SynthHOPEStatic parameters, SI units).
method: factor_graph
motion: {model: constant_pose, pose_noise_t: 1.000e-08, pose_noise_r: 1.000e-07}
graph: {horizon: 30, marginalize: true}
output: {tau_t: 1.000e-07, tau_r: 0.01334}
association: {gate_t: 0.1, gate_r_deg: 20.0}
# tuned: recall-oriented rule on SynthHOPEStatic scenes [0, 1, 2] (tracker experiments): gate_r_deg=20
