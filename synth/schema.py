"""Typed, frozen configuration loaded from YAML: unknown keys, wrong types and out-of-range values are errors
that name the file and the key path (``camera.trajectory.radius``)."""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from posebop.errors import UserError

T = TypeVar("T")


class ConfigError(UserError):
    """A configuration problem; ``str()`` names the file and the key."""


def bounded(default: Any, lo: float | None = None, hi: float | None = None, doc: str = "",
            allow_nonfinite: bool = False) -> Any:
    """A dataclass field with an allowed closed range ``[lo, hi]`` (for numbers, or each number of a list).
    NaN and infinities are refused in every float field (a NaN passes any comparison with a bound) unless
    ``allow_nonfinite``."""
    return dataclasses.field(default=default, metadata={"lo": lo, "hi": hi, "doc": doc,
                                                        "allow_nonfinite": allow_nonfinite})


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp).replace("typing.", ""))


def _convert(value: Any, tp: Any, where: str, meta: Mapping) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where, meta)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{where}: {value!r} matches none of "
                          f"{' | '.join(_type_name(a) for a in args)}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(repr, args))}")
        return value
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_convert(v, a, f"{where}[{i}]", meta) for i, (v, a) in enumerate(zip(value, args,
                                                                                               strict=True)))
        item = args[0] if args else Any
        return tuple(_convert(v, item, f"{where}[{i}]", meta) for i, v in enumerate(value))
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (tp is int and not
                                                                              isinstance(value, int)):
            raise ConfigError(f"{where}: expected {'an integer' if tp is int else 'a number'}, got {value!r}")
        if not meta.get("allow_nonfinite", False) and not math.isfinite(value):
            raise ConfigError(f"{where}: {value!r} is not a finite number")
        lo, hi = meta.get("lo"), meta.get("hi")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise ConfigError(f"{where}: {value!r} is out of range [{lo}, {hi}]")
        return tp(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if tp is Path:
        if not isinstance(value, (str, Path)):
            raise ConfigError(f"{where}: expected a path, got {value!r}")
        return Path(value)
    raise ConfigError(f"{where}: unsupported type {_type_name(tp)}")


def from_dict(cls: type[T], data: Any, where: str = "") -> T:
    """Build dataclass ``cls`` from a mapping, checking keys, types and ranges."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or 'top level'}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = f"{where}.{unknown[0]}" if where else str(unknown[0])
        raise ConfigError(f"{key}: unknown key (allowed: {', '.join(fields)})")
    kwargs = {}
    for name, value in data.items():
        key = f"{where}.{name}" if where else name
        kwargs[name] = _convert(value, hints[name], key, fields[name].metadata)
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        try:
            check()
        except ConfigError as exc:  # check() messages start with the key, so the path stays one dotted name
            raise ConfigError(f"{where + '.' if where else ''}{exc}") from exc
    return obj


def to_dict(obj: Any) -> Any:
    """Plain-data form of a config (for HDF5 / YAML records of the resolved configuration)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A key given twice in one YAML mapping."""

    def __init__(self, key: Any, first_line: int, mark: yaml.Mark) -> None:
        super().__init__(None, None, f"duplicate key {key!r} (first at line {first_line})", mark)
        self.key = key


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key repeated in one mapping (PyYAML silently keeps the last one)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # '<<: *base' merges; its keys may be overridden
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: let PyYAML report it
                continue
            if first is not None:
                raise DuplicateKeyError(key, first, key_node.start_mark)
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads 1e6 and -1e-3 as strings (it wants a dot: 1.0e6); read them as numbers, as YAML 1.2 does.
UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _yaml_problem(exc: yaml.YAMLError) -> tuple[str, str]:
    """(``LINE:COL`` or '', one-line problem) of a PyYAML error."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    text = f"{context}, {problem}" if context else problem
    where = f"{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
    return where, " ".join(text.split())


def parse_yaml(text: str, source: str, line_prefix: bool = True) -> Any:
    """Parse YAML text with :class:`UniqueKeyLoader`; a syntax error or a duplicated key is a one-line
    :class:`ConfigError` naming ``source`` and the line:column (``FILE:LINE:COL: problem``; with
    ``line_prefix=False``, ``SOURCE: problem at line L, column C``, for one-line values such as ``--set``)."""
    try:
        return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
    except DuplicateKeyError as exc:
        if not line_prefix:
            raise ConfigError(f"{source}: duplicate key {exc.key!r}") from None
        raise ConfigError(f"{source}:{exc.problem_mark.line + 1}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        where, problem = _yaml_problem(exc)
        if not where:
            raise ConfigError(f"{source}: not valid YAML ({problem})") from None
        if line_prefix:
            raise ConfigError(f"{source}:{where}: not valid YAML: {problem}") from None
        line, col = where.split(":")
        at = f"column {col}" if line == "1" else f"line {line}, column {col}"
        raise ConfigError(f"{source}: not valid YAML: {problem} at {at}") from None


def apply_override(data: dict, assignment: str) -> None:
    """Apply ``a.b.c=value`` (value parsed as YAML) to a nested dict in place."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment}: expected key=value")
    key, raw = assignment.split("=", 1)
    parts = key.strip().split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--set {assignment}: '{p}' is not a section")
    node[parts[-1]] = parse_yaml(raw, f"--set {key.strip()}", line_prefix=False)


def load_yaml(path: Path) -> dict:
    """Read a YAML mapping; errors name the file (and the line of a syntax error or a duplicated key)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read as text ({exc.__class__.__name__})") from None
    data = parse_yaml(text, str(path))
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data
