"""Wire protocol of a run: key expressions, msgpack messages and their codecs (docs/protocol.md).

Encoding and validation, no networking: every process decodes with `decode`, which returns a
valid message dict or raises `BadMessage` (the caller drops and counts it); the evolve request
and its result are built and read here, at both ends.
"""
from __future__ import annotations

import math
import re
from typing import Any, Callable

import msgpack
import numpy as np

from common.curves.encoding import Curve
# (the messages alone: trackers load this module, and the rest of the planner loads numba)
from common.planner.messages import (EvolveRequest, EvolveResult, InitialSeed, Routes,
                                     SharedCurve)

SCHEMA = 1
MAX_MESSAGE_BYTES = 4 * 1024 * 1024
RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
PREFIX = "mapp"


class BadMessage(ValueError):
    """A message that is malformed, oversized, of another schema or run, or replayed."""


# --- key expressions ------------------------------------------------------------------------
def key(run: str, *parts: str) -> str:
    return "/".join((PREFIX, run) + parts)


def agent_alive(run: str, agent: str = "*") -> str:
    return key(run, "agent", agent, "alive")


def agent_inbox(run: str, agent: str) -> str:
    return key(run, "agent", agent, "inbox")


def coordinator_alive(run: str) -> str:
    return key(run, "coordinator", "alive")


def coordinator_inbox(run: str) -> str:
    return key(run, "coordinator", "inbox")


def shared(run: str, robot: str = "*") -> str:
    return key(run, "shared", robot)


def progress(run: str) -> str:
    return key(run, "progress")


def tracker_alive(run: str, tracker: str = "*") -> str:
    return key(run, "tracker", tracker, "alive")


def tracker_inbox(run: str, tracker: str) -> str:
    return key(run, "tracker", tracker, "inbox")


def pose(run: str, robot: str = "*") -> str:
    return key(run, "pose", robot)


def clock(run: str, robot: str = "*") -> str:
    return key(run, "clock", robot)


def halt(run: str) -> str:
    return key(run, "halt")


def last_segment(key_expr: str, from_end: int = 1) -> str:
    return str(key_expr).split("/")[-from_end]


# --- messages -------------------------------------------------------------------------------
# Required fields and their types, per message type. Extra fields are allowed (forward
# compatible); missing or mistyped ones make the message bad.
_NUM = (int, float)
_FIELDS: dict[str, dict[str, Any]] = {
    "ready": {"agent": str, "pid": int, "host": str},
    "assign": {"agent": str, "robot": int, "scenario": dict},
    "evolve": {"request": int, "epoch": int, "robot": int, "reference": int, "others": dict},
    "result": {"request": int, "epoch": int, "robot": int, "curve": dict, "cost": _NUM,
               "violation": _NUM, "evaluations": int, "cpu_s": _NUM},
    "decision": {"request": int, "robot": int, "accepted": bool, "version": int},
    "shared": {"robot": int, "version": int, "curve": dict},
    "fetch": {"robot": int, "version": int},
    "epoch": {"epoch": int, "cost": _NUM, "violation": _NUM},
    "stop": {"reason": str},
    "error": {"reason": str},
    "plan": {"robot": str, "entry": dict, "scenario": dict},
    "start": {"t0": _NUM},
    "pose": {"robot": str, "t": _NUM, "x": _NUM, "y": _NUM, "psi": _NUM},
    "tracked": {"robot": str, "summary": dict},
    # progress may be inf (parked at the goal); NaN is refused by the _NUM check
    "progress": {"robot": str, "k": int, "progress": _NUM, "t": _NUM, "s": _NUM, "x": _NUM,
                 "y": _NUM, "psi": _NUM},
    "halt": {"robot": str, "reason": str, "t": _NUM},
}


def encode(mtype: str, run: str, sender: str, seq: int, **body: Any) -> bytes:
    msg = {"schema": SCHEMA, "type": mtype, "run": run, "sender": sender, "seq": seq, **body}
    return msgpack.packb(msg, use_bin_type=True)


def decode(payload: bytes, run: str) -> dict:
    if len(payload) > MAX_MESSAGE_BYTES:
        raise BadMessage(f"oversized message ({len(payload)} bytes)")
    try:
        msg = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types on junk
        raise BadMessage(f"undecodable: {type(exc).__name__}") from None
    if not isinstance(msg, dict):
        raise BadMessage("not a map")
    if msg.get("schema") != SCHEMA:
        raise BadMessage(f"schema {msg.get('schema')!r} is not {SCHEMA}")
    if msg.get("run") != run:
        raise BadMessage("another run")
    mtype = msg.get("type")
    spec = _FIELDS.get(mtype) if isinstance(mtype, str) else None
    if spec is None:
        raise BadMessage(f"unknown type {mtype!r}")
    if not isinstance(msg.get("sender"), str) or not _is_int(msg.get("seq")):
        raise BadMessage("missing sender/seq")
    for name, typ in spec.items():
        value = msg.get(name)
        if typ is int:
            ok = _is_int(value)
        elif typ is _NUM:
            ok = _is_int(value) or (isinstance(value, float) and not math.isnan(value))
        elif typ is bool:
            ok = isinstance(value, bool)
        else:
            ok = isinstance(value, typ)
        if not ok:
            raise BadMessage(f"{mtype}.{name}: bad or missing")
    return msg


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def n_control_of(scenario) -> Callable[[int], int]:
    """robot index -> the control points its path has in this run (IndexError for no robot)."""
    counts = [scenario.planner.n_control_for(r.id) for r in scenario.robots]

    def of(robot: int) -> int:
        if not _is_int(robot) or not 0 <= robot < len(counts):
            raise IndexError(robot)
        return counts[robot]
    return of


def curve_from_wire(data: dict, n_control: int) -> Curve:
    """A curve from a message, checked for the shape this run expects."""
    try:
        curve = Curve.from_wire(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise BadMessage(f"bad curve: {exc}") from None
    pts, w = curve.control_points, curve.weights
    if (pts.shape != (n_control, 2) or w.shape != (n_control,) or not np.all(np.isfinite(pts))
            or not np.all(np.isfinite(w)) or not np.all(w > 0)
            or not (math.isfinite(curve.speed) and curve.speed > 0)):
        raise BadMessage("curve of the wrong shape or with non-finite values")
    return curve


class ReplayGuard:
    """Drops messages whose (sender, seq) is not newer than the last one seen from that sender."""

    def __init__(self):
        self.last: dict[str, int] = {}

    def fresh(self, msg: dict) -> bool:
        sender, seq = msg["sender"], msg["seq"]
        if seq <= self.last.get(sender, -1):
            return False
        self.last[sender] = seq
        return True

    def accept(self, payload: bytes, run: str) -> tuple[dict | None, str | None]:
        """(message, None) for a valid, fresh message of `run`; (None, why) otherwise."""
        try:
            msg = decode(payload, run)
        except BadMessage as exc:
            return None, str(exc).split(" (")[0]
        if not self.fresh(msg):
            return None, "replayed"
        return msg, None


# --- the evolve request and its result ------------------------------------------------------
def evolve_body(request_id: int, request: "EvolveRequest",
                inline: tuple[int, int, Curve] | None = None, share: int = 1) -> dict:
    """The `evolve` message's fields; `inline` (robot, version, curve): a shared curve sent
    along, the one accepted last; `share` > 1: as many runs' agents compute at once, so the
    agent takes that fraction of its cores (docs/protocol.md)."""
    body = {"request": request_id, "epoch": request.epoch, "robot": request.robot,
            "reference": request.reference.version,
            "others": {str(o.robot): o.version for o in request.others}}
    if share > 1:
        body["share"] = int(share)
    if inline is not None:
        robot, version, curve = inline
        body["inline"] = {"robot": robot, "version": version, "curve": curve.to_wire()}
    if request.seed is not None:
        planned = request.seed.planned
        body["seed"] = {"planned": None if planned is None else planned.to_wire(),
                        "others": {str(j): c.to_wire() for j, c in request.seed.others}}
    if request.routes is not None:
        body["routes"] = [{"free": np.asarray(f).tolist(), "weights": np.asarray(w).tolist()}
                          for f, w in request.routes]
    return body


def routes_from_wire(routes: Any, n_free: int) -> Routes:
    """The route seeds of an `evolve` message, checked for the shape this run expects."""
    try:
        out = tuple((np.asarray(r["free"], dtype=float), np.asarray(r["weights"], dtype=float))
                    for r in routes)
    except (KeyError, TypeError, ValueError):
        raise BadMessage("evolve.routes: malformed") from None
    for free, weights in out:
        if (free.shape != (n_free, 2) or weights.shape != (n_free,)
                or not np.all(np.isfinite(free)) or not np.all(np.isfinite(weights))
                or not np.all(weights > 0)):
            raise BadMessage("evolve.routes: a route of the wrong shape or with bad values")
    return out


def seed_from_wire(seed: Any, robot: int, n_control_of: Callable[[int], int]) -> "InitialSeed":
    """The epoch-0 seed of robot `robot`'s `evolve` message (its planned curve and the
    resolved others'); `n_control_of(j)`: robot j's control points (IndexError out of range)."""
    try:
        planned = (None if seed["planned"] is None
                   else curve_from_wire(seed["planned"], n_control_of(robot)))
        others = tuple(sorted((int(j), curve_from_wire(c, n_control_of(int(j))))
                              for j, c in seed["others"].items()))
    except IndexError:
        raise BadMessage("evolve.seed: robot out of range") from None
    except (KeyError, TypeError, ValueError, AttributeError):
        raise BadMessage("evolve.seed: malformed") from None
    return InitialSeed(planned, others)


def evolve_share(msg: dict) -> int:
    """How many runs' agents compute at once, by an `evolve` message (1 without `share`)."""
    share = msg.get("share", 1)
    if isinstance(share, bool) or not isinstance(share, int) or not 1 <= share <= 1 << 16:
        raise BadMessage("evolve.share: must be a whole number from 1 to 65536")
    return share


def evolve_versions(msg: dict) -> dict[int, int]:
    """The versions an `evolve` message names: robot -> version of every other robot."""
    try:
        return {int(r): int(v) for r, v in msg["others"].items()}
    except (TypeError, ValueError):
        raise BadMessage("evolve.others: bad robot or version") from None


def inline_from_wire(inline: Any, n_robots: int, n_control_of: Callable[[int], int]
                     ) -> tuple[int, int, Curve]:
    """(robot, version, curve) of an `evolve` message's inline curve."""
    try:
        robot, version = int(inline["robot"]), int(inline["version"])
        if not 0 <= robot < n_robots or version < 1:
            raise BadMessage("inline curve: robot or version out of range")
        return robot, version, curve_from_wire(inline["curve"], n_control_of(robot))
    except (KeyError, TypeError, ValueError):
        raise BadMessage("inline curve: malformed") from None


def evolve_request(msg: dict, versions: dict[int, int],
                   resolve: Callable[[int, int], Curve]) -> "EvolveRequest":
    """The request of an `evolve` message; `resolve(robot, version)` gives each curve it names."""
    robot = msg["robot"]
    reference = resolve(robot, msg["reference"])
    others = tuple(SharedCurve(r, v, resolve(r, v)) for r, v in sorted(versions.items())
                   if r != robot)
    return EvolveRequest(msg["epoch"], robot, SharedCurve(robot, msg["reference"], reference),
                         others)


def result_body(request_id: int, result: "EvolveResult", stats: dict) -> dict:
    """The `result` message's fields (`stats`: what the agent's process sent, its memory)."""
    return {"request": request_id, "epoch": result.epoch, "robot": result.robot,
            "curve": result.curve.to_wire(), "cost": result.cost, "violation": result.violation,
            "evaluations": result.evaluations, "cpu_s": result.cpu_s,
            "trace": [list(t) for t in result.trace], "stats": stats}


def result_from_wire(msg: dict, n_control_of: Callable[[int], int]) -> "EvolveResult":
    """The result of a (decoded) `result` message; BadMessage for a curve of the wrong shape
    (`n_control_of(robot)`: the control points robot `robot`'s path has)."""
    try:
        n_control = n_control_of(msg["robot"])
    except (IndexError, TypeError):
        raise BadMessage("result: robot out of range") from None
    curve = curve_from_wire(msg["curve"], n_control)
    trace = tuple((float(c), float(v)) for c, v in msg.get("trace", [])
                  if isinstance(c, (int, float)) and isinstance(v, (int, float)))
    return EvolveResult(msg["epoch"], msg["robot"], curve, float(msg["cost"]),
                        float(msg["violation"]), msg["evaluations"], float(msg["cpu_s"]), trace)
