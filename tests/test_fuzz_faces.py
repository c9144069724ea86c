"""Every outward face under hostile input (hypothesis): mutated scenarios (`mapp run`), plans
(`mapp validate`), db-CBS instances and nav2 maps (`mapp import`), each case run in process in a
worker capped at 2 GB above its start-up size and given a time limit (benchmarks/fuzz.py).

Each case must end in a plan, a refusal (exit 2, one line naming the file and field, no
traceback), a run without a feasible plan (exit 3) or a verdict (`mapp validate` 0 or 1):
never in a traceback, a hang, the memory cap or a dead worker. MAPP_FUZZ_EXAMPLES sets the
examples per face (a few in the suite; `python -m benchmarks.fuzz --examples N` for more).
"""
from __future__ import annotations

import copy
import json
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, currently_in_test_context, event, given, settings
from hypothesis import strategies as st

from benchmarks.fuzz import Faces
from common.importers.pgm import write_pgm
from common.importers.toml_out import toml_text
from common.world.scenario import builtin_names, builtin_path
from helpers import base_scenario_dict, plan_with_motions

pytestmark = pytest.mark.timeout(900)

EXAMPLES = int(os.environ.get("MAPP_FUZZ_EXAMPLES", "6"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))
RUN = ["--transport", "inprocess", "--no-track", "--no-figures", "--epochs", "1",
       "--evaluations", "20", "--extra-epochs", "0"]

# --------------------------------------------------------------------------- mutations

def _nested(depth: int):
    out = [0]
    for _ in range(depth):
        out = [out]
    return out


_HOSTILE = [0, -1, 1, 1e-300, -1e-300, 1e308, -1e308, 1e-6, 1e7, 2 ** 63, 10 ** 40,
            float("nan"), float("inf"), -float("inf"), "", "1e-300", "x", True, None, [], {},
            _nested(40), 180, 1e17, -4e4, 3.2e4]
_SCALES = [1e-300, 1e-30, 1e-6, 1e-3, 1e3, 1e6, 1e30, 1e300, -1.0]
_junk = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5)
    | st.sampled_from(_HOSTILE),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=3),
    max_leaves=8)


def _slots(node, out=None):
    """Every (container, key) of a nested document."""
    out = [] if out is None else out
    items = node.items() if isinstance(node, dict) else enumerate(node) \
        if isinstance(node, list) else ()
    for key, value in items:
        out.append((node, key))
        _slots(value, out)
    return out


def mutate(data, doc, rounds: int = 3):
    """Up to `rounds` edits anywhere in `doc`: delete, replace by a hostile value or junk,
    scale a number, grow a list by repeating an item, add a key."""
    for _ in range(data.draw(st.integers(1, rounds), label="edits")):
        slots = _slots(doc)
        if not slots:
            break
        container, key = data.draw(st.sampled_from(slots), label="slot")
        value = container[key]
        op = data.draw(st.sampled_from(["delete", "hostile", "junk", "scale", "grow", "key"]),
                       label="op")
        if op == "delete":
            del container[key]
        elif op == "hostile":
            container[key] = copy.deepcopy(data.draw(st.sampled_from(_HOSTILE), label="value"))
        elif op == "junk":
            container[key] = data.draw(_junk, label="junk")
        elif op == "scale" and isinstance(value, (int, float)) and not isinstance(value, bool):
            container[key] = value * data.draw(st.sampled_from(_SCALES), label="scale")
        elif op == "grow" and isinstance(value, list) and value:
            times = data.draw(st.sampled_from([2, 10, 300, 5000]), label="times")
            container[key] = value + [copy.deepcopy(value[-1]) for _ in range(times)]
        elif op == "key" and isinstance(value, dict):
            value[data.draw(st.text(max_size=6), label="newkey")] = data.draw(_junk)
    return doc


def rescale(data, doc):
    """A scenario that stays plannable but grows: the world scaled (a 1 km arena), the robots
    slowed, or more robots on a grid (ids unique)."""
    op = data.draw(st.sampled_from(["world", "slow", "team", "none"]), label="rescale")
    if op == "world":
        k = data.draw(st.sampled_from([10.0, 300.0, 3000.0]), label="factor")
        ws = doc["workspace"]
        for key in ws:
            ws[key] *= k
        for ob in doc.get("obstacles", []):
            if "polygon" in ob:
                ob["polygon"] = [[k * x, k * y] for x, y in ob["polygon"]]
            else:   # an occupancy grid: its cells grow with the world
                grid = ob["grid"]
                grid["origin"] = [k * grid["origin"][0], k * grid["origin"][1]]
                grid["resolution"] *= k
        for r in doc["robots"]:
            r["start"] = [k * r["start"][0], k * r["start"][1], r["start"][2]]
            r["goal"] = [k * r["goal"][0], k * r["goal"][1], r["goal"][2]]
    elif op == "slow":
        k = data.draw(st.sampled_from([0.1, 0.01]), label="factor")
        defaults = doc.setdefault("robot_defaults", {})
        for key, value in (("v_min", 0.05), ("v_pref", 0.1), ("v_max", 0.1)):
            defaults[key] = k * defaults.get(key, value)
        for r in doc["robots"]:
            for key in ("v_min", "v_pref", "v_max"):
                r.pop(key, None)
    elif op == "team":
        count = data.draw(st.sampled_from([10, 40, 150]), label="robots")
        ws = doc["workspace"]
        side = int(np.ceil(np.sqrt(count)))
        xs = np.linspace(ws["xmin"], ws["xmax"], side + 2)[1:-1]
        ys = np.linspace(ws["ymin"], ws["ymax"], side + 2)[1:-1]
        doc["robots"] = [{"id": f"t{k}", "start": [float(xs[k % side]), float(ys[k // side]), 0.0],
                          "goal": [float(xs[-1 - k % side]), float(ys[-1 - k // side]), 0.0]}
                         for k in range(count)]
    return doc


def _json(doc) -> str:
    return json.dumps(doc)   # NaN and infinity written as JSON's non-standard tokens


# --------------------------------------------------------------------------- checks


def refusal_line(stderr: str) -> str:
    """The line saying why (after argparse's usage line; before an importer's assumptions)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    if lines and lines[0].startswith("usage:"):
        return lines[-1]
    return lines[0] if lines else ""


def check(outcome, allowed) -> None:
    """The case ended as a user may see a command end (module docstring)."""
    problem = outcome.problem()
    if currently_in_test_context():   # statistics: --hypothesis-show-statistics
        event(f"{outcome.argv[0]}: {problem.split(':')[0] if problem else f'exit {outcome.code}'}")
    assert problem is None, f"{outcome.argv}: {problem}"
    assert outcome.code in allowed, f"{outcome.argv}: exit {outcome.code}\n{outcome.stderr}"
    assert "Traceback" not in outcome.stderr, outcome.stderr
    if outcome.code == 2:
        line = refusal_line(outcome.stderr)
        assert line.startswith("mapp") and ": " in line, f"{outcome.argv}: {outcome.stderr!r}"


@pytest.fixture(scope="module")
def faces():
    with Faces() as f:
        yield f


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


# --------------------------------------------------------------------------- faces

def _with_grid(compact: bool) -> dict:
    """The base scenario with its block as an occupancy grid (0.1 m cells), inline or in the
    compact form plan files carry: the grid obstacle is a face of its own."""
    from common.world.occupancy import OccupancyGrid
    doc = base_scenario_dict()
    rows = ["." * 32] * 8 + ["." * 14 + "####" + "." * 14] * 4 + ["." * 32] * 8
    entry = {"grid": {"origin": [-1.6, -1.0], "resolution": 0.1, "rows": rows}}
    if compact:
        cells = np.array([[{".": 0, "#": 1}[c] for c in row] for row in rows], np.int8)
        entry = OccupancyGrid(cells, 0.1, (-1.6, -1.0)).to_document()
    doc["obstacles"] = [entry]
    return doc


SCENARIOS = [tomllib.loads(builtin_path(n).read_text()) for n in builtin_names()] \
    + [base_scenario_dict(), _with_grid(False), _with_grid(True)]


@FUZZ
@given(data=st.data())
def test_run_ends_in_a_plan_or_a_refusal(faces, room, data):
    doc = rescale(data, copy.deepcopy(data.draw(st.sampled_from(SCENARIOS), label="base")))
    if data.draw(st.booleans(), label="mutate"):
        doc = mutate(data, doc)
    path = room / "scenario.json"
    path.write_text(_json(doc))
    flags = data.draw(st.sampled_from([[], ["--seed", str(10 ** 30)], ["--epochs", "0"],
                                       ["--disturbance", "nan"], ["--agent-wait", "inf"]]))
    check(faces.run(["run", str(path), *RUN, "--out", str(room / "out"), *flags]), (0, 2, 3))


@pytest.fixture(scope="module")
def plan(faces, room):
    out = room / "made"
    outcome = faces.run(["run", "scenario1-2", *RUN, "--out", str(out)])
    assert outcome.code in (0, 3), outcome.stderr
    return json.loads((out / "plan.json").read_text())


@FUZZ
@given(data=st.data())
def test_validate_ends_in_a_verdict_or_a_refusal(faces, room, plan, data):
    # half the cases with a diff-drive robot's motions to mutate
    doc = plan_with_motions(plan) if data.draw(st.booleans(), label="motions") else plan
    doc = mutate(data, copy.deepcopy(doc), rounds=4)
    path = room / "plan.json"
    path.write_text(_json(doc))
    extra = data.draw(st.sampled_from([[], ["--scenario", "scenario1-2"]]))
    check(faces.run(["validate", str(path), *extra]), (0, 1, 2))


DBCBS = {"environment": {"min": [0, 0], "max": [4, 3], "obstacles": [
    {"type": "box", "center": [2.0, 1.5], "size": [0.6, 0.4]}]},
    "robots": [{"type": "unicycle_first_order_0", "start": [0.6, 0.6, 0], "goal": [3.4, 0.7, 0]},
               {"type": "unicycle_first_order_0_sphere", "start": [0.6, 2.4, 0],
                "goal": [3.4, 2.3, 0]}]}


@FUZZ
@given(data=st.data())
def test_dbcbs_import_ends_in_a_scenario_or_a_refusal(faces, room, data):
    doc = mutate(data, copy.deepcopy(DBCBS), rounds=4)
    path = room / "instance.yaml"
    text = yaml.safe_dump(doc)
    if data.draw(st.booleans(), label="text edit"):   # YAML 1.1's number forms, raw damage
        text = text.replace("0.6", data.draw(st.sampled_from(["1e-300", "1.0e308", "6e-1",
                                                              "[0.6", "0x1F", "~"])))
    path.write_text(text)
    out = room / "instance.toml"
    out.unlink(missing_ok=True)
    check(faces.run(["import", "dbcbs", str(path), "-o", str(out)]), (0, 2))


MAP = {"image": "map.pgm", "resolution": 0.05, "origin": [-1.0, -0.5, 0.0],
       "occupied_thresh": 0.65, "free_thresh": 0.196, "negate": 0, "mode": "trinary"}
TEAM = {"robot_defaults": {"radius": 0.05, "safety_radius": 0.1},
        "robots": [{"id": "a", "start": [-0.6, -0.2, 0.0], "goal": [0.6, 0.2, 0.0]}]}


def _image(data) -> np.ndarray:
    pixels = np.full((20, 40), 254, dtype=np.uint8)
    pixels[0, :] = pixels[-1, :] = pixels[:, 0] = pixels[:, -1] = 0
    pixels[8:12, 18:22] = 0
    kind = data.draw(st.sampled_from(["room", "noise", "checker"]), label="image")
    if kind == "noise":
        rng = np.random.default_rng(data.draw(st.integers(0, 100)))
        pixels[1:-1, 1:-1] = np.where(rng.random((18, 38)) < 0.2, 0, 254)
    elif kind == "checker":
        pixels = (np.add.outer(np.arange(400), np.arange(400)) % 2 * 254).astype(np.uint8)
    return pixels


def _damaged(data, raw: bytes) -> bytes:
    op = data.draw(st.sampled_from(["none", "header", "truncate", "bytes"]), label="pgm")
    if op == "header":
        width = data.draw(st.sampled_from([b"0", b"-3", b"99999999999", b"9" * 400, b"x"]))
        return raw.replace(b"40 20", width + b" 20", 1).replace(b"400 400", width + b" 400", 1)
    if op == "truncate":
        return raw[: data.draw(st.integers(0, len(raw)))]
    if op == "bytes":
        return raw[:10] + data.draw(st.binary(max_size=64)) + raw[10:]
    return raw


@FUZZ
@given(data=st.data())
def test_rosmap_import_ends_in_a_scenario_or_a_refusal(faces, room, data):
    meta = mutate(data, copy.deepcopy(MAP), rounds=2)
    if data.draw(st.booleans(), label="device"):
        meta["image"] = data.draw(st.sampled_from(["/dev/zero", "/dev/null", ".", "nothing"]))
    (room / "map.yaml").write_text(yaml.safe_dump(meta))
    plain = data.draw(st.booleans(), label="plain")
    write_pgm(room / "map.pgm", _image(data), plain=plain)
    (room / "map.pgm").write_bytes(_damaged(data, (room / "map.pgm").read_bytes()))
    team = mutate(data, copy.deepcopy(TEAM), rounds=2)
    try:
        text = toml_text(team)
    except (TypeError, ValueError, AttributeError):   # not TOML: JSON text then, refused
        text = _json(team)
    (room / "team.toml").write_text(text)
    out = room / "map.toml"
    out.unlink(missing_ok=True)
    check(faces.run(["import", "rosmap", str(room / "map.yaml"), "--robots",
                     str(room / "team.toml"), "-o", str(out)]), (0, 2))


def test_not_files_and_huge_files_are_refused_by_every_reader(faces, room):
    """A FIFO, a device and a folder, given where each command expects a file."""
    fifo = room / "pipe.toml"
    if not fifo.exists():
        os.mkfifo(fifo)
    for path in (str(fifo), "/dev/zero", str(room)):
        for argv in (["run", path, *RUN], ["validate", path],
                     ["import", "dbcbs", path, "-o", str(room / "x.toml")]):
            check(faces.run(argv), (2,))
