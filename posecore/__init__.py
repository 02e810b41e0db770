"""The project's common core, used by every package: SE(3) maths (geometry), the config framework (config), the
local/Ray engine (engine), the command-line conventions (cli), the one user-error type (errors), bundled-file
lookup (resources) and modules imported on first use (lazy). Plain numpy/scipy/pydantic; no file format, no
rendering.
"""

# The one place of the version: pyproject.toml reads it (tool.setuptools.dynamic), --version shows it.
__version__ = "0.1.0"

# What other packages may import from this one: every module: the common core is there to be used
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("posecore.*",)
