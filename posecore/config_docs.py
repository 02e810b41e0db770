"""Markdown reference pages from config models' JSON schema (types, choices, bounds, descriptions) and their
defaults (``scripts/config_docs.py`` writes ``docs/config.md`` with it).

Each section (a nested model) gets a table; defaults come from the default instance, so a section whose defaults
differ by place (``noise.xy`` and ``noise.z``) shows each place's own.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import sys
import typing
from collections.abc import Sequence
from pathlib import Path

from pydantic import TypeAdapter

from posecore.config import to_dict

# A root: (section title, the command that reads it, the config model).
Root = tuple[str, str, type]


def _number(value: float) -> str:
    return str(value) if isinstance(value, int) else f"{value:g}"


def _bounds(prop: dict) -> str:
    lo = prop.get("minimum", prop.get("exclusiveMinimum"))
    hi = prop.get("maximum", prop.get("exclusiveMaximum"))
    lo_b = "(" if "exclusiveMinimum" in prop else "["
    hi_b = ")" if "exclusiveMaximum" in prop else "]"
    if lo is not None and hi is not None:
        return f"{lo_b}{_number(lo)}, {_number(hi)}{hi_b}"
    if lo is not None:
        return f"{'>' if lo_b == '(' else '>='} {_number(lo)}"
    if hi is not None:
        return f"{'<' if hi_b == ')' else '<='} {_number(hi)}"
    return ""


_TYPE_NAMES = {"number": "number", "integer": "integer", "boolean": "bool", "string": "string", "null": "null"}


def _type(prop: dict) -> tuple[str, str]:
    """(type text, allowed values text) of a JSON-schema property."""
    if "$ref" in prop:
        return "section", ""
    if "enum" in prop:
        return "choice", " | ".join(f"`{v}`" for v in prop["enum"])
    if "const" in prop:
        return f"`{prop['const']}`", ""
    if "anyOf" in prop:
        members = [_type(m) for m in prop["anyOf"]]
        allowed = "; ".join(a for _, a in members if a)
        return " or ".join(t for t, _ in members), allowed
    kind = prop.get("type")
    if kind == "array":
        if "prefixItems" in prop:
            items = [_type(p) for p in prop["prefixItems"]]
            allowed = {a for _, a in items if a}
            text = f"[{', '.join(t for t, _ in items)}]"
            return text, (f"each {allowed.pop()}" if len(allowed) == 1 else "; ".join(sorted(allowed)))
        item_type, item_allowed = _type(prop.get("items", {}))
        return f"list of {item_type}", (f"each {item_allowed}" if item_allowed else "")
    if kind == "string" and prop.get("format") == "path":
        return "path", ""
    return _TYPE_NAMES.get(kind, kind or "any"), _bounds(prop)


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _doc(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return "" if doc.startswith(f"{cls.__name__}(") else doc  # dataclasses' generated signature is no doc


def _section(path: str, cls: type, default: dict, defs: dict, seen: set, out: list[str]) -> None:
    schema = defs[cls.__name__]
    out.append(f"### `{path}`" if path else "### top level")
    out.append("")
    if cls.__name__ not in seen and _doc(cls):
        out += [_doc(cls), ""]
    elif cls.__name__ in seen:
        out += [f"Keys as in the other `{cls.__name__}` sections; the defaults here are this place's.", ""]
    seen.add(cls.__name__)
    out += ["| key | type | default | allowed | description |", "|---|---|---|---|---|"]
    nested = []
    for f in dataclasses.fields(cls):
        prop = schema["properties"][f.name]
        kind, allowed = _type(prop)
        key = f"{path}.{f.name}" if path else f.name
        if kind == "section":
            nested.append((key, _field_class(cls, f.name), default[f.name]))
            out.append(f"| `{f.name}` | section | see [`{key}`](#{_anchor(key)}) | | |")
            continue
        if kind == "list of section":  # a list of sections: its item's keys, with their field defaults
            item = typing.get_args(_field_class(cls, f.name))[0]
            nested.append((f"{key}[]", item, _field_defaults(item)))
            kind = f"list of [`{key}[]`](#{_anchor(key)}) sections"
        value = json.dumps(default[f.name]) if f.name in default else "required"
        out.append(f"| `{f.name}` | {_cell(kind)} | `{_cell(value)}` | {_cell(allowed)} | "
                   f"{_cell(prop.get('description', ''))} |")
    out.append("")
    for key, sub, sub_default in nested:
        _section(key, sub, sub_default, defs, seen, out)


def _field_defaults(cls: type) -> dict:
    """Plain defaults of the fields of ``cls`` that have one (for a model that has required fields)."""
    out = {}
    for f in dataclasses.fields(cls):
        default = getattr(cls, f.name, dataclasses.MISSING)
        if default is not dataclasses.MISSING and not isinstance(default, dataclasses.Field):
            out[f.name] = to_dict(default) if dataclasses.is_dataclass(default) else \
                json.loads(json.dumps(default, default=str))
    return out


def _anchor(key: str) -> str:
    """GitHub's heading anchor of ``### `key` ``: lower case, punctuation but '-' and '_' dropped."""
    return key.replace(".", "").replace("[]", "").lower()


def _field_class(cls: type, name: str) -> type:
    return typing.get_type_hints(cls)[name]


def render(intro: str, roots: Sequence[Root]) -> str:
    """The Markdown text: ``intro``, then a section per root with a table per nested model."""
    out = [intro]
    for title, command, root in roots:
        out += [f"## {title} (`{command}`)", ""]
        defs = TypeAdapter(root).json_schema(ref_template="#/$defs/{model}").get("$defs", {})
        defs[root.__name__] = TypeAdapter(root).json_schema()
        _section("", root, to_dict(root()), defs, set(), out)
    return "\n".join(out).rstrip() + "\n"


def write_or_check(text: str, out: Path, check: bool, command: str) -> int:
    """Write ``text`` to ``out``; with ``check`` write nothing and return 1 when ``out`` differs (naming
    ``command``, the one that regenerates it)."""
    if check:
        current = out.read_text() if out.is_file() else ""
        if current != text:
            print(f"{out}: out of date; run {command}", file=sys.stderr)
            return 1
        return 0
    out.write_text(text)
    return 0
