"""Plan files (docs/formats.md) and atomic output."""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from common.curves.encoding import Curve
from common.world import limits
from common.world.document import shown
from common.world.model import MOTION_MODELS, Scenario
from common.curves.nurbs import knot_vector
from common.plans.ramp import SpeedProfile

PLAN_FORMAT = "mapp-plan/1"
DIFF_DRIVE = "diff-drive"            # the one model whose entries have motions
TURN, DRIVE = "turn", "drive"        # the kinds of a motion
DIRECTIONS = ("forward", "reverse")  # of a drive
REPORT_FORMAT = "mapp-report/1"


class PlanError(ValueError):
    """A plan file that cannot be read as a mapp-plan/1 document."""


def _umask() -> int:
    """The process's umask, read without setting it (os.umask would race with other threads)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write via a temporary file in the same folder and rename: readers never see half a file.
    The file gets the permissions a plain open() would give it (mkstemp's are 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_text(data: dict) -> str:
    return json.dumps(_finite(data), indent=2) + "\n"


def compact_json_text(data: dict) -> str:
    """`json_text` without the indentation, for a document only a program reads (json's C
    encoder does not indent: a service's checkpoint of scenario1-8 in 0.8 ms instead of 3.3,
    once per epoch while the next epoch waits)."""
    return json.dumps(_finite(data), separators=(",", ":"))


def write_json(path: str | os.PathLike, data: dict) -> None:
    atomic_write_text(path, json_text(data))


def robot_entry(robot_id: str, degree: int, curve: Curve, length: float,
                clamped: bool, a_max: float | None = None,
                motions: list[dict] | None = None) -> dict:
    """A plan's entry of one robot; with `motions` (a diff-drive robot's turns on the spot and
    its drive, docs/formats.md) it also names the model, without them it is the paper's."""
    return {
        "id": robot_id,
        "degree": degree,
        "knots": knot_vector(len(curve.weights), degree, clamped).tolist(),
        "control_points": curve.control_points.tolist(),
        "weights": curve.weights.tolist(),
        "speed": float(curve.speed),
        "length": float(length),
        "travel_time": float(SpeedProfile(float(length), float(curve.speed), a_max).travel_time),
        # optional, absent means 0 (plans without waiting are as they were)
        **({"departure": float(curve.departure)} if curve.departs_late else {}),
        # optional, absent means constant speed (docs/formats.md: the ramped timing)
        **({"a_max": float(a_max)} if a_max is not None else {}),
        # optional, absent means the paper's unicycle driving its curve forward
        **({"model": DIFF_DRIVE, "motions": motions} if motions is not None else {}),
    }


def make_plan(scenario: Scenario, curves: list[Curve], lengths: list[float], *, seed: int,
              feasible: bool, cost: float, violation: float) -> dict:
    return {
        "format": PLAN_FORMAT,
        "scenario": scenario.to_dict(),
        "seed": seed,
        "feasible": bool(feasible),
        "cost": float(cost),
        "violation": float(violation),
        "robots": [robot_entry(r.id, scenario.planner.degree, c, L,
                              scenario.planner.clamped_knots, r.a_max)
                   for r, c, L in zip(scenario.robots, curves, lengths)],
    }


def _floats(value) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":   # strings, booleans, ragged or mixed lists
        raise ValueError("must be numbers (a list of them, or of [x, y] pairs)")
    return array.astype(float)


def _points(value) -> np.ndarray:
    """Control points, at most `control_points` of them (the dense check's bases grow with
    them)."""
    if isinstance(value, list):
        limits.check("control_points", len(value), "")
    return _floats(value)


def _number(value) -> float:
    """A finite JSON number (not a string that reads as one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"must be a number, got {shown(value)}")
    result = float(value)
    if not math.isfinite(result):
        raise ValueError(f"must be finite, got {shown(value)}")
    return result


def _non_negative(value) -> float:
    result = _number(value)
    if result < 0:
        raise ValueError(f"must be >= 0, got {shown(value)}")
    return result


def _positive(value) -> float:
    result = _number(value)
    if not result > 0:
        raise ValueError(f"must be > 0, got {shown(value)}")
    return result


def _speed(value) -> float:
    result = _number(value)
    cap = limits.limit("speed_m_s")
    if not 0 < result <= cap:
        raise ValueError(f"must be in (0, {limits.size_text(cap)}] m/s, got {shown(value)}")
    return result


def _degree(value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise ValueError(f"must be an integer, got {shown(value)}")
    if value < 2:
        raise ValueError("must be >= 2 (a degree-1 curve has corners, with no curvature bound)")
    limits.check("degree", value, "")
    return int(value)


def _identifier(value) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"must be a non-empty string, got {value!r}")
    return value


def _field(where: str, entry: dict, name: str, convert):
    if name not in entry:
        raise PlanError(f"{where}.{name}: missing")
    try:
        return convert(entry[name])
    except limits.LimitError as exc:
        raise PlanError(f"{where}.{name}: {exc.reason}") from None
    except (TypeError, ValueError, OverflowError) as exc:
        raise PlanError(f"{where}.{name}: {exc}") from None


def read_plan(path: str | os.PathLike) -> dict:
    """A plan file, refused (PlanError) unless it is a mapp-plan/1 document every reader can
    take: every field of the right type and range, its sizes within common.world.limits."""
    try:
        data = json.loads(limits.read_file(path, "plan_file_bytes"))
    except limits.LimitError as exc:
        raise PlanError(f"{path}: {exc}") from None
    except RecursionError:
        raise PlanError(f"{path}: cannot read plan: nested too deeply") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:   # ValueError: JSON, digits
        raise PlanError(f"{path}: cannot read plan: {getattr(exc, 'strerror', None) or exc}") \
            from None
    try:
        limits.check_document(data)
    except limits.LimitError as exc:
        raise PlanError(f"{path}: {exc}") from None
    return check_plan(data, str(path))


def check_plan(data: Any, path: str = "<plan>") -> dict:
    """The checks of `read_plan` on a parsed document (a service's submission)."""
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise PlanError(f"{path}: format: expected {PLAN_FORMAT!r}")
    robots = data.get("robots")
    if not isinstance(robots, list) or not robots:
        raise PlanError(f"{path}: robots: expected a non-empty list")
    reason = limits.exceeded("robots", len(robots))
    if reason:
        raise PlanError(f"{path}: robots: {reason}")
    if "scenario" in data and not isinstance(data["scenario"], dict):
        raise PlanError(f"{path}: scenario: expected the scenario as planned (a table)")
    ids = []
    for i, r in enumerate(robots):
        where = f"{path}: robots[{i}]"
        if not isinstance(r, dict):
            raise PlanError(f"{where}: expected an object")
        degree = _field(where, r, "degree", _degree)
        points = _field(where, r, "control_points", _points)
        knots = _field(where, r, "knots", _floats)
        weights = _field(where, r, "weights", _floats)
        speed = _field(where, r, "speed", _speed)
        ids.append(_field(where, r, "id", _identifier))
        for optional in ("length", "travel_time"):   # metres, seconds
            if r.get(optional) is not None:
                _field(where, r, optional, _non_negative)
        if r.get("a_max") is not None:   # m/s^2: the ramps the timing assumes
            _field(where, r, "a_max", _positive)
        if r.get("departure") is not None:
            try:
                _non_negative(r["departure"])
            except ValueError as exc:
                raise PlanError(f"{where}.departure: must be a finite number >= 0 (seconds): "
                                f"{exc}") from None
        check_entry_motions(where, r)
        n = len(weights) if weights.ndim == 1 else -1   # a bare number has no length
        if (weights.ndim != 1 or points.shape != (n, 2) or knots.shape != (n + degree + 1,)
                or degree >= n or not np.all(np.isfinite(points))
                or not np.all(np.isfinite(knots)) or not np.all(np.isfinite(weights))
                or not np.all(weights > 0) or np.any(np.diff(knots) < 0)
                or not knots[n] > knots[degree] or not (speed > 0 and np.isfinite(speed))):
            raise PlanError(f"{where}: inconsistent degree/knots/control_points/weights/speed")
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise PlanError(f"{path}: robots: duplicate id {', '.join(duplicates)}")
    return data


def _model_name(value) -> str:
    if value not in MOTION_MODELS:
        raise ValueError(f"unknown motion model {shown(value)}; expected one of "
                         f"{', '.join(MOTION_MODELS)}")
    return value


def _direction(value) -> str:
    if value not in DIRECTIONS:
        raise ValueError(f"unknown direction {shown(value)}; expected forward or reverse")
    return value


_MOTION_FIELDS = {TURN: (("angle", _number), ("start", _non_negative),
                         ("duration", _non_negative)),
                  DRIVE: (("direction", _direction), ("start", _non_negative),
                          ("duration", _non_negative), ("speed", _speed))}


def check_entry_motions(where: str, entry: dict) -> None:
    """An entry's `model` and `motions`: at most a start turn, exactly one drive, at most a
    goal turn, in that order, each field of its type and range (what they must agree with,
    the robot and the curve, is the dense check's: common.plans.validate)."""
    model = _field(where, entry, "model", _model_name) if "model" in entry else None
    if "motions" not in entry:
        return
    if model != DIFF_DRIVE:
        named = f"its model is {shown(model)}" if model else "it names no model: a unicycle"
        raise PlanError(f"{where}.motions: only a {DIFF_DRIVE} entry has motions ({named})")
    motions = entry["motions"]
    if not isinstance(motions, list):
        raise PlanError(f"{where}.motions: expected a list of motions, got {shown(motions)}")
    # No size limit of its own: the order below ends a list at its fourth motion.
    drives = 0
    for j, motion in enumerate(motions):
        at = f"{where}.motions[{j}]"
        if not isinstance(motion, dict):
            raise PlanError(f"{at}: expected an object (a turn or a drive)")
        kind = motion.get("kind")
        if kind not in _MOTION_FIELDS:
            raise PlanError(f"{at}.kind: expected \"turn\" or \"drive\", got {shown(kind)}")
        for name, convert in _MOTION_FIELDS[kind]:
            _field(at, motion, name, convert)
        if kind == DRIVE:
            drives += 1
            if drives > 1:
                raise PlanError(f"{at}: a second drive (an entry drives its curve once)")
        elif j > 0 and motions[j - 1].get("kind") == TURN:
            raise PlanError(f"{at}: a turn right after a turn (at most one turn before the "
                            f"drive, the start turn, and one after it, the goal turn)")
    if drives == 0:
        raise PlanError(f"{where}.motions: no drive (exactly one drive of the curve)")
