"""Reading the YAML documents other tools write (db-CBS instances, nav2 map files)."""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml

from common.importers import ImportFormatError
from common.world import limits


# libyaml's parser where PyYAML has it (ten times faster; the same types: PyYAML resolves them)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# A number as yaml-cpp reads one for nav2 and db-CBS (`as<double>()`): YAML 1.1, which PyYAML
# follows, reads 1e-300 and 1.0e308 (no dot, or no sign after the e) as strings.
_NUMBER = re.compile(r"[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?")


def read_yaml(path: Path) -> dict[str, Any]:
    file = str(path)
    try:
        text = limits.read_file(path, "yaml_file_bytes").decode("utf-8-sig")
    except limits.LimitError as exc:
        raise ImportFormatError(file, exc.field, exc.reason) from None
    except FileNotFoundError:
        raise ImportFormatError(file, "<file>", "no such file") from None
    except OSError as exc:
        raise ImportFormatError(file, "<file>", f"cannot read file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ImportFormatError(file, "<file>", f"not UTF-8 text ({exc.reason})") from None
    depth = _nesting(text)
    if depth > limits.limit("nesting_depth"):
        raise ImportFormatError(file, "<file>", f"nested {depth} levels deep; the limit is "
                                                f"{int(limits.limit('nesting_depth'))}")
    try:
        data = yaml.load(text, Loader=_LOADER)
        limits.check_document(data)
    except limits.LimitError as exc:
        raise ImportFormatError(file, exc.field, exc.reason) from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        reason = getattr(exc, "problem", None) or str(exc)
        raise ImportFormatError(file, "<file>", f"invalid YAML{at}: {reason}") from None
    except (ValueError, OverflowError, RecursionError) as exc:   # e.g. an integer's digits
        raise ImportFormatError(file, "<file>", f"invalid YAML: {str(exc)[:200]}") from None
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


def _nesting(text: str) -> int:
    """An upper estimate of how deep a YAML text nests (block indentation, `- ` items and
    flow brackets), taken before parsing: PyYAML recurses once per level."""
    deepest, indents = 0, []
    for line in text.splitlines():
        body = line.lstrip(" ")
        if not body or body.startswith("#"):
            continue
        indent = len(line) - len(body)
        while indents and indents[-1] >= indent:
            indents.pop()
        indents.append(indent)
        dashes = len(body) - len(body.lstrip("- "))   # "- - x": nested sequences on one line
        flow = depth = 0
        for ch in body:
            if ch in "[{":
                depth += 1
                flow = max(flow, depth)
            elif ch in "]}":
                depth -= 1
        deepest = max(deepest, len(indents) + dashes // 2 + flow)
    return deepest


def number(file: str, field: str, v: Any) -> float:
    if isinstance(v, str) and _NUMBER.fullmatch(v.strip()):
        v = float(v)   # 1e-300: a number to yaml-cpp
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
