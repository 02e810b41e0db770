"""No package imports another's internals: every import of one package's module by another names a module in
that package's declared public surface (``PUBLIC`` in its ``__init__.py``: module names, ``pkg.*`` for every
module) or the package itself, and never a private name. The test suite, the benchmarks and the scripts are
tools of the checkout that look inside the packages on purpose; they are not held to it."""

import ast
import fnmatch
import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ["posecore", "posebop", "poserender", "poseview", "poseeval", "poseestimate", "synth", "tracker",
            "pandaloop", "research"]


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def cross_imports():
    """``(file:line, importing package, imported module, imported name or None)`` of every cross-package import."""
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found = [(a.name, None) for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    # ``from pkg.sub import mod`` imports the module pkg.sub.mod when there is one
                    found = [(f"{node.module}.{a.name}", None) if _is_module(f"{node.module}.{a.name}")
                             else (node.module, a.name) for a in node.names]
                else:
                    continue
                for module, name in found:
                    if module.split(".")[0] in PACKAGES and module.split(".")[0] != pkg:
                        yield f"{path.relative_to(ROOT)}:{node.lineno}", pkg, module, name


def public_surface(pkg: str) -> tuple[str, ...]:
    return importlib.import_module(pkg).PUBLIC


def violations() -> list[str]:
    bad = []
    for where, _, module, name in cross_imports():
        owner = module.split(".")[0]
        surface = public_surface(owner)
        if module != owner and not any(fnmatch.fnmatchcase(module, p) for p in surface):
            bad.append(f"{where}: {module} is not in {owner}.PUBLIC")
        elif name is not None and name.startswith("_"):
            bad.append(f"{where}: {module}.{name} is private")
        elif name is not None and hasattr(mod := importlib.import_module(module), "__all__") and \
                name not in mod.__all__:
            bad.append(f"{where}: {name} is not in {module}.__all__")
    return bad


def test_every_package_declares_its_public_surface():
    for pkg in PACKAGES:
        surface = public_surface(pkg)
        assert isinstance(surface, tuple), pkg
        for entry in surface:  # each entry names modules of this package that exist
            assert entry.split(".")[0] == pkg and (entry.endswith(".*") or _is_module(entry)), entry


def test_no_package_imports_another_packages_internals():
    assert len(list(cross_imports())) > 100  # the scan sees the imports (a broken scan would pass anything)
    assert violations() == []


def test_the_generator_is_used_only_through_its_api():
    # the generator's internals are its own: the closed loop and the research harness import synth.api only
    users = {module for _, pkg, module, _ in cross_imports() if module.split(".")[0] == "synth"}
    assert users == {"synth.api"}
    import synth.api

    for name in synth.api.__all__:  # every exported name resolves (an entry left behind by a move fails here)
        assert getattr(synth.api, name) is not None
