"""The wheel works outside the checkout: build it, install it into a fresh venv, and run the tiny
generate -> measure -> run -> eval chain with the installed console scripts, from a folder outside the checkout.

No network: the fresh venv gets the dependencies from this interpreter's site-packages through a .pth file (the
wheel is installed with --no-deps); the checkout's editable install (its ``__editable__`` .pth and finder) is left
out, so every project module and data file must come from the wheel (the test asserts they do).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("posecore", "posebop", "poseview", "poseeval", "poserender", "synth", "tracker", "poseestimate",
            "pandaloop")
# What a clean checkout would not hand to the build (caches, local data, earlier builds).
_NOT_SOURCE = {".git", ".venv", "data", "build", "dist", "__pycache__", ".pytest_cache", ".ruff_cache"}
TINY = ["--num-scenes", "1", "--frames", "10", "--set", "name=Tiny", "--set", "scene.objects.count=[4, 4]",
        "--set", "scene.camera.intrinsics={width: 160, height: 120, fx: 153.55, fy: 153.55, cx: 81.44, cy: 59.59}"]


def _copy_source(dst: Path) -> Path:
    """The checkout's source tree (what a clean clone has), so that building never writes into the checkout."""
    shutil.copytree(ROOT, dst, ignore=lambda _d, names: [n for n in names
                                                         if n in _NOT_SOURCE or n.endswith(".egg-info")])
    return dst


def _dependency_pth() -> str:
    """A .pth that puts this interpreter's site-packages (the dependencies) on the fresh venv's path and runs
    their .pth hooks (cmeel's, which finds pinocchio), but not the checkout's editable install."""
    lines: list[str] = []
    for site in dict.fromkeys(Path(sysconfig.get_paths()[k]) for k in ("purelib", "platlib")):
        lines.append(str(site))
        for pth in sorted(site.glob("*.pth")):
            if pth.name.startswith("__editable__"):
                continue
            for line in pth.read_text().splitlines():
                if line.startswith(("import ", "import\t")):
                    lines.append(line)
                elif line.strip() and not line.startswith("#"):
                    path = (site / line.strip()).resolve()
                    if path != ROOT and ROOT not in path.parents:  # an old-style (egg-link) editable install
                        lines.append(str(path))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, Path]:
    """(the wheel, the fresh venv's bin folder)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = _copy_source(tmp / "src")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp / "dist"), str(src)], check=True, capture_output=True, timeout=300)
    (wheel,) = (tmp / "dist").glob("temporal_pose-*.whl")
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    (Path(site) / "_temporal_pose_test_deps.pth").write_text(_dependency_pth())
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)],
                   check=True, capture_output=True, timeout=300)
    return wheel, env_dir / "bin"


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env["LP_NUM_THREADS"] = "1"
    return env


def _run(bin_dir: Path, cwd: Path, *args: str) -> str:
    proc = subprocess.run([str(bin_dir / args[0]), *args[1:]], cwd=cwd, env=_env(), capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, f"{' '.join(args)}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_wheel_ships_the_packages_and_their_data_files_only(installed):
    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == set(PACKAGES)  # no tests/, research/, benchmarks/, scripts/, nor a generic name
    for package in PACKAGES:  # every file of the source packages, data included, is in the wheel
        for path in (ROOT / package).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts:
                assert path.relative_to(ROOT).as_posix() in names, path
    assets = [p for p in (ROOT / "assets").rglob("*") if p.is_file()]
    assert assets  # the top-level HOPE stand-ins, mapped into poserender/assets/ at build time
    for path in assets:
        assert f"poserender/{path.relative_to(ROOT).as_posix()}" in names, path


def test_installed_packages_and_bundled_files_come_from_the_wheel_not_the_checkout(installed, tmp_path):
    _, bin_dir = installed
    code = ("import json, synth, tracker, posecore, posebop, poseview, poseeval, poserender; "
            "from synth.bundled import CONFIGS_DIR; from synth.measure.profile import PROFILES_DIR; "
            "from poserender.library import default_models_dir; from tracker.config import PRESETS_DIR; "
            "mods = (synth, tracker, posecore, posebop, poseview, poseeval, poserender); "
            "print(json.dumps([m.__file__ for m in mods] + "
            "[str(p) for p in (CONFIGS_DIR, PROFILES_DIR, default_models_dir(), PRESETS_DIR)]))")
    paths = [Path(p) for p in json.loads(_run(bin_dir, tmp_path, "python", "-c", code))]
    venv_dir = bin_dir.parent
    for p in paths:
        assert venv_dir in p.parents and ROOT not in p.parents, p
        assert p.exists(), p
    configs = _run(bin_dir, tmp_path, "synth", "configs").splitlines()
    assert {line.split()[0] for line in configs} >= {"synth_hope_static", "synth_hope_dynamic", "demo_static"}
    assert all(len(line.split()) > 3 for line in configs)  # each with its description
    assert "const-pose-recall" in _run(bin_dir, tmp_path, "tracker", "presets")
    assert "build-templates" in _run(bin_dir, tmp_path, "estimate", "--help")
    assert _run(bin_dir, tmp_path, "pandaloop", "configs").startswith("panda_tracking: ")


def test_installed_console_scripts_run_generate_measure_track_eval(installed, tmp_path):
    _, bin_dir = installed
    _run(bin_dir, tmp_path, "synth", "generate", "synth_hope_static", "--out", "Tiny", "--quiet", *TINY)
    assert len(list((tmp_path / "Tiny/test/000000/rgb").glob("*.png"))) == 10
    _run(bin_dir, tmp_path, "synth", "measure", "Tiny", "--profile", "cosypose", "--out", "meas", "--quiet")
    per_frame = tmp_path / "meas/cosypose_Tiny-test.csv"
    assert len(per_frame.read_text().splitlines()) > 1
    # output thresholds loose enough that 10 frames give tracked rows (the tuned presets need longer tracks)
    (tmp_path / "loose.yaml").write_text("output: {tau_t: 1.0, tau_r: 1.0}\n")
    _run(bin_dir, tmp_path, "tracker", "run", "Tiny", "--detections", str(per_frame), "--preset",
         "const-pose-recall", "--config", "loose.yaml", "--out", "tracked/constpose_Tiny-test.csv")
    tracked = tmp_path / "tracked/constpose_Tiny-test.csv"
    assert len(tracked.read_text().splitlines()) > 1 and tracked.with_suffix(".h5").is_file()
    _run(bin_dir, tmp_path, "tracker", "eval", "Tiny", str(per_frame), str(tracked), "--out", "eval.json")
    results = json.loads((tmp_path / "eval.json").read_text())["results"]
    assert [r["name"] for r in results] == ["cosypose", "constpose"]
    assert all(r["summary"]["submitted"] > 0 for r in results)
