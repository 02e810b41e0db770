"""BOP evaluation: VSD / MSSD / MSPD errors, bop_toolkit's matching, average recall and precision.

Faithful to bop_toolkit's BOP19 protocol (``eval_bop19_pose.py``): errors of the top ``inst_count`` estimates per
target, greedy matching by score with strict thresholds, recall per threshold and its mean (AR). Precision uses
the same errors and thresholds (see :mod:`poseeval.scoring` for which estimates count as submitted).

Nothing here imports MuJoCo at import time: only :mod:`poserender.alone` does, lazily, for VSD.
"""

# What other packages may import from this one: the command and the scoring API
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("poseeval.cli", "poseeval.scoring")
