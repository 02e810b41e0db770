"""The project's own file formats, one module each with its reader and writer (layouts in docs/formats.md):

- :mod:`posebop.formats.sidecar`: ``{csv stem}.sidecar.json``, per-row extras of a BOP results CSV;
- :mod:`posebop.formats.scene_extra`: ``scene_extra.h5``, what a generated scene's BOP files lack;
- :mod:`posebop.formats.tracks`: the tracker's output ``.h5``, every track state per frame.

Each file carries a ``format`` name and a ``version``. Readers refuse another format or a version they do not
know; files written before the version field existed (the HDF5 files) are read as version 1, which is what
they are: version 1 is that layout unchanged, the field only added.
"""

from __future__ import annotations

from pathlib import Path

from posebop.errors import BopFormatError


def check_version(path: Path, found_format: object, found_version: object, expected_format: str,
                  known_versions: tuple[int, ...], absent_is_v1: bool = True) -> int:
    """The version of a file whose ``format`` / ``version`` fields read ``found_*`` (None = absent: version 1
    of ``expected_format`` when ``absent_is_v1``, else refused); BopFormatError naming the file for another
    format or an unknown version."""
    if found_format is None and found_version is None:
        if absent_is_v1:
            return 1
        raise BopFormatError(f"{path}: no 'format' and 'version' fields, so not a {expected_format} file")
    # HDF5 attributes come back as numpy scalars: compare and show them as plain values
    found_format, found_version = (v.item() if hasattr(v, "item") else v for v in (found_format, found_version))
    if found_format != expected_format:
        raise BopFormatError(f"{path}: format {found_format!r} is not {expected_format!r}")
    try:
        version = int(found_version) if int(found_version) == found_version else None
    except (TypeError, ValueError):
        version = None
    if version not in known_versions:
        known = ", ".join(map(str, known_versions))
        raise BopFormatError(f"{path}: {expected_format} version {found_version!r} is not known to this "
                             f"version of the project (known: {known}); update the project to read it")
    return version
