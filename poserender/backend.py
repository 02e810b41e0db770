"""Choosing MuJoCo's off-screen GL backend: EGL (GPU when present, Mesa llvmpipe otherwise) or OSMesa."""

from __future__ import annotations

import os
import subprocess
import sys

from posecore.lazy import lazy_module

BACKENDS = ("egl", "osmesa")
_PROBE = "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); r = mujoco.Renderer(m, 8, 8); r.render()"


def _works(backend: str) -> bool:
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0


def select_backend(forced: str | None = None) -> str:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) and return the backend used.

    ``forced`` (or the environment variable ``SYNTH_GL``) names a backend; otherwise an explicit ``MUJOCO_GL``
    is kept, else EGL is tried and OSMesa is the fallback. Must run before ``mujoco`` is imported.
    """
    choice = forced or os.environ.get("SYNTH_GL")
    if choice:
        if choice not in BACKENDS:
            raise ValueError(f"unknown render backend '{choice}', choose one of {', '.join(BACKENDS)}")
    elif os.environ.get("MUJOCO_GL") in BACKENDS:
        choice = os.environ["MUJOCO_GL"]
    else:
        choice = next((b for b in BACKENDS if _works(b)), None)
        if choice is None:
            raise RuntimeError("no off-screen GL backend works: install libegl1 libopengl0 libgl1-mesa-dri "
                               "(EGL) or libosmesa6 (OSMesa); see README")
    if "mujoco" in sys.modules and os.environ.get("MUJOCO_GL") != choice:
        raise RuntimeError(f"mujoco was imported before the render backend was chosen (MUJOCO_GL="
                           f"{os.environ.get('MUJOCO_GL')!r}, wanted {choice!r})")
    os.environ["MUJOCO_GL"] = choice
    os.environ["PYOPENGL_PLATFORM"] = choice
    return choice


def ensure_backend() -> str | None:
    """This process's backend, chosen now (:func:`select_backend`) unless MuJoCo is already imported (then the
    ``MUJOCO_GL`` it was imported with, None if unset). Called before starting worker processes that render, it
    hands them the choice through the environment they inherit, instead of a probe subprocess in each."""
    if "mujoco" not in sys.modules:
        return select_backend()
    return os.environ.get("MUJOCO_GL")


def _backend_before_mujoco() -> None:
    ensure_backend()


# Stands for the ``mujoco`` module in modules that render: the backend is chosen and MuJoCo imported at the first
# attribute access, so importing those modules starts no subprocess and leaves ``os.environ`` alone.
mujoco = lazy_module("mujoco", before=_backend_before_mujoco)
