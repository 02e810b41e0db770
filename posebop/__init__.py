"""The BOP file format, in one place: dataset layout, scene files, model info, results CSV.

Both halves of the project (``synth`` writes datasets, ``tracker`` reads them and writes results) go through
this package, so that millimetres and row-major rotation lists appear nowhere else. Everything here is plain
numpy + json; no rendering, no GTSAM.
"""

# The one place of the version: pyproject.toml reads it (tool.setuptools.dynamic), --version shows it.
__version__ = "0.1.0"
