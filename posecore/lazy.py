"""Modules imported on first use, so that importing the project's modules loads no heavy library and changes no
environment variable (OpenCV's import sets ``LD_LIBRARY_PATH``)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


class LazyModule:
    """Stands for the module ``name``: ``before()`` (if given) runs and the module is imported at the first
    attribute access. The module's names are then copied onto the stand-in, so later accesses cost what an
    attribute of the module costs (rendering and the 1 kHz control loop use them on every step)."""

    def __init__(self, name: str, before: Callable[[], object] | None = None) -> None:
        self._name = name
        self._before = before

    def __getattr__(self, attr: str):  # only called for names not yet copied
        if attr.startswith("__"):
            raise AttributeError(attr)
        if self._before is not None:
            self._before()
        module = importlib.import_module(self._name)
        self.__dict__.update(vars(module))
        return getattr(module, attr)


def lazy_module(name: str, before: Callable[[], object] | None = None) -> LazyModule:
    """A stand-in for ``import name`` that imports on first use, after ``before()``."""
    return LazyModule(name, before)


def lazy_exports(names: Mapping[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for a module that re-exports ``names`` (name -> the module defining it), each
    imported on first access: a package's public surface in one visible table, importing it loads nothing."""

    def __getattr__(name: str) -> object:
        if name not in names:
            raise AttributeError(name)
        return getattr(importlib.import_module(names[name]), name)

    def __dir__() -> list[str]:
        return sorted(names)

    return __getattr__, __dir__
