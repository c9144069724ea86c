"""Writing a scenario document as TOML (the stdlib reads TOML but does not write it)."""
from __future__ import annotations

import json
import math
import textwrap
from typing import Any, Iterable


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"not a finite number: {v!r}")
        return repr(v)   # shortest text that reads back as the same float
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)   # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):   # an inline table (its keys are bare keys)
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _comment(lines: Iterable[str], width: int = 98) -> list[str]:
    out = []
    for text in lines:
        wrapped = textwrap.wrap(str(text), width - 2, break_on_hyphens=False) or [""]
        out += [f"# {line}".rstrip() for line in wrapped]
    return out


def toml_text(doc: dict, header: Iterable[str] = (), notes: dict[str, list[str]] | None = None) -> str:
    """`doc` (name, workspace, robot_defaults, obstacles, robots, planner) as TOML.

    `header` lines become comments at the top; `notes[section]` comments above a section
    (section names as in the document, e.g. "robot_defaults")."""
    notes = notes or {}
    out = _comment(header)
    if out:
        out.append("")
    if "name" in doc:
        out.append(f"name = {_value(doc['name'])}")
        out.append("")
    for section in ("workspace", "robot_defaults", "planner"):
        if doc.get(section):
            out += _comment(notes.get(section, []))
            out.append(f"[{section}]")
            out += [f"{k} = {_value(v)}" for k, v in doc[section].items()]
            out.append("")
    for section in ("obstacles", "robots"):
        items = doc.get(section) or []
        out += _comment(notes.get(section, [])) if items else []
        for item in items:
            out.append(f"[[{section}]]")
            out += [f"{k} = {_value(v)}" for k, v in item.items()]
            out.append("")
    return "\n".join(out).rstrip("\n") + "\n"
