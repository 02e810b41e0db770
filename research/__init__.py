"""The research harness: experiments, sensitivity and track-accuracy studies over the public APIs of synth,
tracker and poseeval. Not installed; run from the repository root (``python -m research``)."""

# What other packages may import from this one: nothing: the harness sits on top of the house
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ()
