# The paper's short-horizon baseline: the same method (constant pose, recall-oriented) on the last 3 frames.
# Older information is forgotten rather than marginalised, and so is a track unseen for 3 frames (0.1 s).
method: factor_graph
motion: {model: constant_pose, pose_noise_t: 1.0e-8, pose_noise_r: 1.0e-7}
graph: {horizon: 3, marginalize: false}
tracks: {max_unseen_s: 0.1}
output: {tau_t: 2.5e-5, tau_r: 1.2e-4}
