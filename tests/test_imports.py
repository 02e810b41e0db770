"""Importing any module of the packages (the research harness too) does no work: no subprocess, no environment
change, no MuJoCo or OpenCV loaded (the render backend is chosen on first use)."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ["posecore", "posebop", "poseview", "poseeval", "poserender", "poseestimate", "synth", "tracker",
            "pandaloop", "research"]

CHECK = """
import importlib, os, pkgutil, subprocess, sys
before = dict(os.environ)
spawned = []
real = subprocess.Popen.__init__
def spy(self, *a, **k):
    spawned.append(a[0] if a else k.get("args"))
    real(self, *a, **k)
subprocess.Popen.__init__ = spy
names = []
for pkg in sys.argv[1:]:
    p = importlib.import_module(pkg)
    for m in pkgutil.walk_packages(p.__path__, pkg + "."):
        if not m.name.endswith("__main__"):
            importlib.import_module(m.name)
            names.append(m.name)
changed = sorted(k for k in set(before) | set(os.environ) if before.get(k) != os.environ.get(k))
loaded = [m for m in ("mujoco", "cv2") if m in sys.modules]
print(len(names), spawned, changed, loaded)
"""


def test_importing_every_module_does_no_work():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", CHECK, *PACKAGES], cwd=ROOT, env=env, capture_output=True,
                         text=True, check=True).stdout.split(" ", 1)
    assert int(out[0]) > 80  # every module was imported
    assert out[1].strip() == "[] [] []"  # no subprocess, no environment variable, neither library


def test_mujoco_is_imported_only_through_the_backend_chooser():
    # a plain `import mujoco` that runs first makes MuJoCo pick its default (windowed) GL and rendering fails
    import ast

    direct = []
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
                if any(n == "mujoco" or (n or "").startswith("mujoco.") for n in names):
                    direct.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert direct == []
