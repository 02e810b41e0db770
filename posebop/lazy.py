"""Modules imported on first use, so that importing the project's modules loads no heavy library and changes no
environment variable (OpenCV's import sets ``LD_LIBRARY_PATH``)."""

from __future__ import annotations

import importlib
from types import ModuleType


class LazyModule:
    """Stands for the module ``name``: it is imported at the first attribute access."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str):
        if self._module is None:
            self._module = importlib.import_module(self._name)
        return getattr(self._module, attr)


def lazy_module(name: str) -> LazyModule:
    """A stand-in for ``import name`` that imports on first use."""
    return LazyModule(name)
