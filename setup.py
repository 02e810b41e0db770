"""The one build step pyproject.toml cannot declare: the top-level ``assets/`` (the HOPE stand-ins) goes into the
wheel as ``poserender/assets/``, where ``poserender.library`` finds it through ``importlib.resources``."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ASSETS = Path(__file__).resolve().parent / "assets"


class BuildPyWithAssets(build_py):
    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads the checkout's assets/ in place
            return
        out = Path(self.build_lib) / "poserender" / "assets"
        for path in sorted(ASSETS.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                target = out / path.relative_to(ASSETS)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)


setup(cmdclass={"build_py": BuildPyWithAssets})
