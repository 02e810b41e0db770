"""The one configuration base of the project: validated, frozen config models (pydantic v2 dataclasses), YAML
loading that refuses duplicated keys and names the line of a syntax error, ``key.path=value`` overrides, merging
a mapping over a config, and the translation of a pydantic ``ValidationError`` into one line
``SOURCE: key.path: problem`` (a :class:`~posecore.errors.ConfigError`).

A config model is declared as::

    @config_model
    class BlurConfig:
        fraction: Float = Field(0.0, ge=0.0, le=1.0, description="...")

``config_model`` makes a frozen pydantic dataclass that refuses unknown keys (``extra="forbid"``) and NaN or
infinite floats (``allow_inf_nan=False``). Scalars are strict (``Float``, ``Int``, ``Bool``, ``Str``: ``"1"`` is
not a number, ``true`` is not a number, ``1.0`` is not an integer; an integer is a valid float), while lists
become tuples and strings become paths. Dataclasses rather than ``BaseModel`` so that ``dataclasses.replace``
(which re-validates), ``dataclasses.fields``, ``asdict`` and positional construction keep working for callers.
Cross-field checks are ``@model_validator(mode="after")`` methods raising ``ValueError("key: problem")``.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

import annotated_types
import yaml
from pydantic import ConfigDict, Field, Strict, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as _pydantic_dataclass
from typing_extensions import dataclass_transform  # typing has it from Python 3.11 only

from posecore.errors import ConfigError

T = TypeVar("T")

MODEL_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)

# Strict scalars: YAML gives real types, so a quoted number or a boolean where a number belongs is a mistake
Float = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]


@dataclass_transform(frozen_default=True, field_specifiers=(Field,))
def config_model(cls: type[T]) -> type[T]:
    """``cls`` as a frozen pydantic dataclass with :data:`MODEL_CONFIG`."""
    return _pydantic_dataclass(frozen=True, config=MODEL_CONFIG)(cls)


# --------------------------------------------------------------------------------------- validation and errors
def validate(cls: type[T], data: Any, source: str = "<config>") -> T:
    """``cls`` built from plain data (a mapping as read from YAML); a problem raises one-line ConfigError
    ``SOURCE: key.path: problem`` (the first problem pydantic reports)."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: top level must be a mapping, got {_short(data)}")
    try:
        return TypeAdapter(cls).validate_python(dict(data))
    except ValidationError as exc:
        raise ConfigError(f"{source}: {describe_error(cls, exc)}") from None


def to_dict(obj: Any) -> Any:
    """Plain data of a config (lists for tuples, strings for paths), as YAML and HDF5 records store it."""
    return TypeAdapter(type(obj)).dump_python(obj, mode="json")


def merge(base: T, data: Any, source: str) -> T:
    """A new config: the mapping ``data`` (nested as in the YAML) over ``base``, section by section (a key
    absent from ``data`` keeps the value of ``base``); validated like :func:`validate`."""
    if data is None:
        return base
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: top level must be a mapping, got {_short(data)}")
    return validate(type(base), _deep_merge(to_dict(base), data), source)


def _deep_merge(base: dict, over: Mapping) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _unwrap(tp: Any) -> tuple[Any, list]:
    """(the bare type, its annotated metadata) of ``Annotated[...]`` (nested ones flattened)."""
    metadata: list = []
    while typing.get_origin(tp) is Annotated:
        tp, *extra = typing.get_args(tp)
        metadata = [*extra, *metadata]
    return tp, metadata


def _field_types(cls: Any) -> dict[str, tuple[Any, list]]:
    """Field name -> (type, constraint metadata) of a config model."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out = {}
    for f in dataclasses.fields(cls):
        tp, metadata = _unwrap(hints[f.name])
        info = getattr(cls, "__pydantic_fields__", {}).get(f.name)
        out[f.name] = (tp, [*metadata, *(info.metadata if info is not None else [])])
    return out


def _walk(cls: Any, loc: Sequence) -> tuple[str, Any, list, bool]:
    """Follow a pydantic error location through the types of ``cls``: (dotted key path with ``[i]`` for list
    items, type and constraints at its end (None when unknown), whether a union was crossed). Union member tags
    that pydantic puts into the location are skipped."""
    path, tp, metadata, crossed = "", cls, [], False
    for part in loc:
        tp, more = _unwrap(tp)
        metadata = more
        origin = typing.get_origin(tp)
        if origin in (typing.Union, types.UnionType):
            members = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(members) == 1:
                tp, metadata = _unwrap(members[0])
                origin = typing.get_origin(tp)
            elif isinstance(part, str):  # a union member tag such as "literal['all']"
                crossed = True
                tp = next((m for m in members if _tag_matches(m, part)), None)
                continue
        if isinstance(part, int):
            path += f"[{part}]"
            args = typing.get_args(tp)
            if origin is tuple and args and args[-1] is not Ellipsis:
                tp, metadata = _unwrap(args[part]) if part < len(args) else (None, [])
            else:
                tp, metadata = _unwrap(args[0]) if args else (None, [])
        elif isinstance(part, str):
            path += f".{part}" if path else part
            fields = _field_types(tp) if tp is not None and dataclasses.is_dataclass(tp) else {}
            tp, metadata = fields.get(part, (None, []))
        else:
            tp, metadata = None, []
    return path, tp, metadata, crossed


def _tag_matches(member: Any, tag: str) -> bool:
    bare, _ = _unwrap(member)
    origin = typing.get_origin(bare)
    name = getattr(origin or bare, "__name__", str(origin or bare)).lower()
    return tag.lower().startswith(name) or (origin is typing.Literal and tag.startswith("literal["))


def _bounds(metadata: list) -> tuple[Any, Any, bool, bool]:
    """(lower, upper, lower is open, upper is open) from Ge/Gt/Le/Lt constraints."""
    lo = hi = None
    lo_open = hi_open = False
    for m in metadata:
        if isinstance(m, annotated_types.Ge):
            lo = m.ge
        elif isinstance(m, annotated_types.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, annotated_types.Le):
            hi = m.le
        elif isinstance(m, annotated_types.Lt):
            hi, hi_open = m.lt, True
        elif hasattr(m, "metadata"):  # a FieldInfo inside Annotated
            sub = _bounds(list(m.metadata))
            lo, lo_open = (sub[0], sub[2]) if sub[0] is not None else (lo, lo_open)
            hi, hi_open = (sub[1], sub[3]) if sub[1] is not None else (hi, hi_open)
    return lo, hi, lo_open, hi_open


_EXPECTED = {"float_type": "a number", "float_parsing": "a number", "int_type": "an integer",
             "int_parsing": "an integer", "int_from_float": "an integer", "bool_type": "true or false",
             "bool_parsing": "true or false", "string_type": "a string", "tuple_type": "a list",
             "list_type": "a list", "dataclass_type": "a mapping", "dict_type": "a mapping",
             "model_type": "a mapping", "path_type": "a path", "literal_error": None}


def describe_error(cls: type, exc: ValidationError) -> str:
    """``key.path: problem`` for the first error of a ``ValidationError`` raised while validating ``cls``."""
    err = exc.errors(include_url=False)[0]
    kind, loc, value = err["type"], err["loc"], err.get("input")
    ctx = err.get("ctx") or {}
    if kind == "value_error":  # a model validator's ValueError: its message starts with the field key
        path, _, _, _ = _walk(cls, loc)
        message = str(ctx.get("error", err["msg"]))
        return f"{path}.{message}" if path else message
    if kind in ("unexpected_keyword_argument", "extra_forbidden"):
        path, _, _, _ = _walk(cls, loc)
        parent, _, _ = _walk(cls, loc[:-1])[1:]
        allowed = [f.name for f in dataclasses.fields(parent)] if parent is not None and \
            dataclasses.is_dataclass(parent) else []
        return f"{path}: unknown key" + (f" (allowed: {', '.join(allowed)})" if allowed else "")
    path, tp, metadata, crossed = _walk(cls, loc)
    if crossed:  # a value that fits no member of a union: report the union as a whole, at its key
        errors = exc.errors(include_url=False)
        prefix = _union_prefix(cls, loc)
        whole = errors[0].get("input") if len(errors[0]["loc"]) == len(prefix) + 1 else value
        reasons = "; ".join(dict.fromkeys(_member_text(e) for e in errors))
        return f"{_walk(cls, prefix)[0] or 'top level'}: {_short(whole)} fits none of the allowed forms ({reasons})"
    path = path or "top level"
    if kind in ("missing", "missing_argument"):
        if not isinstance(loc[-1], int):
            return f"{path}: required"
        parent_path, parent, _, _ = _walk(cls, loc[:-1])
        wanted = len(typing.get_args(parent)) if typing.get_origin(parent) is tuple else loc[-1] + 1
        got = f", got {len(value)}" if isinstance(value, (list, tuple)) else ""
        return f"{parent_path}: expected {wanted} values{got}"
    if kind == "too_long" or kind == "too_short":
        expected = ctx.get("max_length") if kind == "too_long" else ctx.get("min_length")
        return f"{path}: expected {expected} values, got {ctx.get('actual_length', len(value))}"
    if kind == "finite_number":
        return f"{path}: {value!r} is not a finite number"
    if kind in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        lo, hi, lo_open, hi_open = _bounds(metadata)
        if lo is not None and hi is not None:
            rng = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
            return f"{path}: {value!r} is out of range {rng}"
        bound = next(v for k, v in ctx.items() if k in ("ge", "gt", "le", "lt"))
        op = {"greater_than_equal": ">=", "greater_than": ">", "less_than_equal": "<=", "less_than": "<"}[kind]
        return f"{path}: {value!r} must be {op} {bound}"
    if kind == "literal_error":
        return f"{path}: {_short(value)} is not one of {ctx.get('expected', '').replace(' or ', ', ')}"
    if kind in _EXPECTED:
        return f"{path}: expected {_EXPECTED[kind]}, got {_short(value)}"
    return f"{path}: {err['msg']} (got {_short(value)})"


def _union_prefix(cls: type, loc: Sequence) -> tuple:
    """The part of ``loc`` before its first union member tag."""
    for i in range(len(loc)):
        if _walk(cls, loc[:i + 1])[3]:
            return tuple(loc[:i])
    return tuple(loc)


def _member_text(err: dict) -> str:
    kind = err["type"]
    if kind == "literal_error":
        return f"not {err.get('ctx', {}).get('expected', '')}"
    items = "".join(f"[{p}]" for p in err["loc"] if isinstance(p, int))
    expected = _EXPECTED.get(kind)
    return f"{items + ': ' if items else ''}{'not ' + expected if expected else err['msg']}"


# ------------------------------------------------------------------------------------------------------ YAML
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
        raise ConfigError(f"{path}: file is missing")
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


def load_model(cls: type[T], path: Path | None, overrides: Sequence[str] = (), base: T | None = None) -> T:
    """``cls`` from the YAML file ``path`` (None: no file) with ``key.path=value`` overrides applied on top, over
    ``base`` (a config whose values the file's keys replace) or over the defaults; errors name the file."""
    data = load_yaml(path) if path is not None else {}
    source = str(path) if path is not None else "<defaults>"
    for assignment in overrides:
        try:
            apply_override(data, assignment)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    return merge(base, data, source) if base is not None else validate(cls, data, source)


def FloatIn(lo: float | None = None, hi: float | None = None) -> Any:  # noqa: N802 (a type, used as one)
    """A strict float type in ``[lo, hi]`` (either bound None: open), for items of tuples."""
    return Annotated[float, Strict(), Field(ge=lo, le=hi)]


def IntIn(lo: int | None = None, hi: int | None = None) -> Any:  # noqa: N802
    """A strict integer type in ``[lo, hi]``."""
    return Annotated[int, Strict(), Field(ge=lo, le=hi)]
