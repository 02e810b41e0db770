"""Shared test set-up: choose the headless GL backend before anything imports MuJoCo."""

import os

os.environ.setdefault("LP_NUM_THREADS", "1")

from poserender.backend import select_backend  # noqa: E402

select_backend()
