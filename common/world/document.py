"""Reading the typed fields of a scenario document (TOML or JSON): numbers, integers, strings,
arrays and tables, each checked against a `Spec`, every refusal a `ScenarioError` naming the
file, the field (a dotted path such as ``robots[2].start``) and the reason."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable


class ScenarioError(ValueError):
    """A scenario that cannot be planned as written. ``str(e) == f"{file}: {field}: {reason}"``."""

    def __init__(self, file: str, field: str, reason: str):
        super().__init__(file, field, reason)  # keeps the exception picklable
        self.file = file
        self.field = field
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.reason}"


def type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        return "array"
    if isinstance(value, dict):
        return "table"
    return type(value).__name__


def table(file: str, field: str, value: Any, allowed: Iterable[str]) -> dict[str, Any]:
    """A dict with only `allowed` keys."""
    if not isinstance(value, dict):
        raise ScenarioError(file, field, f"must be a table, got {type_name(value)}")
    allowed = tuple(allowed)
    for key in value:
        if key not in allowed:
            where = f"{field}.{key}" if field else str(key)
            raise ScenarioError(
                file, where, f"unknown key {key!r} (allowed: {', '.join(allowed)})"
            )
    return value


def require(file: str, field: str, table: dict[str, Any], key: str) -> Any:
    if key not in table:
        raise ScenarioError(file, join(field, key), "missing required field")
    return table[key]


def join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def number(file: str, field: str, value: Any) -> float:
    """A finite int or float (bool is not a number), returned as float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(file, field, f"must be a number, got {type_name(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise ScenarioError(file, field, "number too large") from None
    if not math.isfinite(result):
        raise ScenarioError(file, field, f"must be finite, got {shown(value)}")
    return result


def integer(file: str, field: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(file, field,
                            f"must be an integer, got {type_name(value)} {shown(value)}")
    return value


def string(file: str, field: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ScenarioError(file, field, f"must be a string, got {type_name(value)}")
    return value


def array(file: str, field: str, value: Any) -> list[Any]:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(file, field, f"must be an array, got {type_name(value)}")
    return list(value)


def numbers(file: str, field: str, value: Any, count: int, what: str) -> tuple[float, ...]:
    items = array(file, field, value)
    if len(items) != count:
        raise ScenarioError(file, field, f"must be {what} ({count} numbers), got {len(items)} items")
    return tuple(number(file, f"{field}[{k}]", v) for k, v in enumerate(items))


# --------------------------------------------------------------------------- field specs


@dataclass(frozen=True)
class Spec:
    """How to read one scalar field: `kind` converts/type-checks, `ok` is the range rule."""

    kind: Callable[[str, str, Any], Any]
    ok: Callable[[Any], bool] = lambda v: True
    rule: str = ""


def positive(v: float) -> bool:
    return v > 0


POSITIVE = Spec(number, positive, "must be > 0")
NON_NEGATIVE = Spec(number, lambda v: v >= 0, "must be >= 0")


def at_least(n: int) -> Spec:
    return Spec(integer, lambda v: v >= n, f"must be >= {n}")


def between(lo: int, hi: int, why: str = "") -> Spec:
    return Spec(integer, lambda v: lo <= v <= hi, f"must be in [{lo}, {hi}]{why}")


def boolean(file: str, field: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(file, field, f"must be a boolean, got {type_name(value)}")
    return value


def read(file: str, field: str, value: Any, spec: Spec) -> Any:
    result = spec.kind(file, field, value)
    if not spec.ok(result):
        raise ScenarioError(file, field, f"{spec.rule}, got {shown(value)}")
    return result


def shown(value: Any, width: int = 60) -> str:
    """repr(value) cut to `width` characters, for messages about hostile values."""
    try:
        text = repr(value)
    except (ValueError, RecursionError):   # an integer too long to print, a deep list
        return f"<{type_name(value)}>"
    return text if len(text) <= width else text[: width - 3] + "..."
