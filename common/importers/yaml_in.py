"""Reading the YAML documents other tools write (db-CBS instances, nav2 map files)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml

from common.importers import ImportFormatError


def read_yaml(path: Path) -> dict[str, Any]:
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ImportFormatError(file, "<file>", "no such file") from None
    except OSError as exc:
        raise ImportFormatError(file, "<file>", f"cannot read file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ImportFormatError(file, "<file>", f"not UTF-8 text ({exc.reason})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        reason = getattr(exc, "problem", None) or str(exc)
        raise ImportFormatError(file, "<file>", f"invalid YAML{at}: {reason}") from None
    if not isinstance(data, dict):
        raise ImportFormatError(file, "<root>", f"must be a mapping, got {_kind(data)}")
    return data


def _kind(v: Any) -> str:
    if v is None:
        return "nothing"
    return {bool: "a boolean", int: "a number", float: "a number", str: "a string",
            list: "a list", dict: "a mapping"}.get(type(v), type(v).__name__)


def require(file: str, field: str, table: dict, key: str) -> Any:
    if not isinstance(table, dict):
        raise ImportFormatError(file, field, f"must be a mapping, got {_kind(table)}")
    if key not in table:
        raise ImportFormatError(file, f"{field}.{key}" if field else key, "missing required field")
    return table[key]


def number(file: str, field: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ImportFormatError(file, field, f"must be a number, got {_kind(v)}")
    if not math.isfinite(float(v)):
        raise ImportFormatError(file, field, f"must be finite, got {v!r}")
    return float(v)


def numbers(file: str, field: str, v: Any, counts: tuple[int, ...]) -> list[float]:
    if not isinstance(v, list):
        raise ImportFormatError(file, field, f"must be a list of numbers, got {_kind(v)}")
    if len(v) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise ImportFormatError(file, field, f"must have {want} numbers, got {len(v)}")
    return [number(file, f"{field}[{k}]", x) for k, x in enumerate(v)]


def items(file: str, field: str, v: Any) -> list:
    if v is None:
        return []
    if not isinstance(v, list):
        raise ImportFormatError(file, field, f"must be a list, got {_kind(v)}")
    return v
