"""Files shipped inside the installed packages (configs, presets, estimator profiles, the HOPE stand-ins), found
through ``importlib.resources`` so that they are found the same way in a checkout, an editable install and a
wheel installed anywhere.

A bundled YAML file describes itself in its first comment line (what ``synth configs`` and ``tracker presets``
print).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from posecore.errors import UserError


def package_path(package: str, *parts: str) -> Path:
    """The real filesystem path of ``parts`` inside the installed ``package`` (e.g. ``package_path("tracker",
    "presets")``); it need not exist. Raises UserError when the package is not on the filesystem (imported from
    a zip archive): MuJoCo, PIL and h5py need real files."""
    root = files(package)
    if not isinstance(root, Path):
        raise UserError(f"{package}: installed inside an archive ({root}); install the wheel unpacked "
                        "(pip does) to use its bundled files")
    return root.joinpath(*parts)


def first_comment_line(path: Path) -> str:
    """The one-line description of a bundled YAML file: its first comment line ('' when it has none)."""
    for line in Path(path).read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""
