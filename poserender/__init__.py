"""The MuJoCo scene room, shared by the generator, the estimator, the evaluator and the closed loop, so that none
of them imports another's internals: the model library (``catalog``: the HOPE objects; ``library``: a BOP models
folder as ``ObjectModel`` records in metres), the one scene builder (``scene``), off-screen rendering with an
exact pinhole camera (``renderer``, ``camera``), an object rendered alone at a pose (``alone``) and placement on
the table (``placement``).

MuJoCo is imported on first use, after the GL backend is chosen (``poserender.backend``): importing any module
here starts no subprocess and leaves ``os.environ`` alone.
"""

# What other packages may import from this one: every module: the scene room is there to be used
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("poserender.*",)
