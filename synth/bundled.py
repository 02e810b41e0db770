"""The dataset configs shipped inside the package (``synth/configs/*.yaml``: the paper's two datasets, the demo
and a custom-scene example), reachable by name: ``synth generate synth_hope_static --out DIR``.

Each file's first comment line is its one-line description (``synth configs`` lists them). Paths inside a config
(user meshes, trajectory files) are relative to the config file, so a bundled config finds its bundled mesh.
"""

from __future__ import annotations

from pathlib import Path

from posecore.errors import UserError
from posecore.resources import first_comment_line, package_path

CONFIGS_DIR = package_path("synth", "configs")


def config_names() -> list[str]:
    """Names of the bundled configs (the file stems), sorted."""
    return sorted(p.stem for p in CONFIGS_DIR.glob("*.yaml"))


def bundled_config(name: str) -> Path:
    """The file of the bundled config ``name``; UserError listing the names when there is none."""
    path = CONFIGS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise UserError(f"{name}: neither a file nor a bundled config (bundled: {', '.join(config_names())}; "
                        "see 'synth configs')")
    return path


def config_description(name: str) -> str:
    """The one-line description of the bundled config ``name``."""
    return first_comment_line(bundled_config(name))


def resolve_config(name_or_path: str | Path) -> Path:
    """A config argument as a file: an existing path, or a name without suffix that is not a file (a bundled
    config). Any other path is returned as it is, for the loader to report as missing."""
    path = Path(name_or_path)
    if path.exists() or path.suffix:
        return path
    return bundled_config(str(name_or_path))
