"""The BOP file format, in one place: dataset layout, scene files, model info, results CSV, images, and the
project's own files beside them (formats: sidecars, scene extras, tracks).

Both halves of the project (``synth`` writes datasets, ``tracker`` reads them and writes results) go through
this package, so that millimetres and row-major rotation lists appear nowhere else. Everything here is plain
numpy + json; no rendering, no GTSAM. The maths and conventions it builds on are in ``posecore``.
"""

# What other packages may import from this one: every module: the file format is there to be used
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("posebop.*",)
