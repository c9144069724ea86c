"""Scenario loading and validation (common.world.scenario; the format: docs/formats.md)."""
from __future__ import annotations

import copy
import json
import math
import pickle
import sys
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.world.model import PLANNER_FIELDS, ROBOT_DEFAULT_FIELDS, PlannerConfig, Robot, Scenario  # noqa: E402
from common.world.scenario import (  # noqa: E402
    ScenarioError,
    builtin_names,
    builtin_path,
    load_scenario,
    scenario_from_dict,
)

# --------------------------------------------------------------------------- built-ins

TH = math.degrees(math.atan2(1.4, 2.6))
# the paper's scenario 1 (docs/method.md), degrees: (start, goal)
SCENARIO1 = [
    ((-1.3, -0.7, TH), (1.3, 0.7, TH)),
    ((-1.3, 0.7, -TH), (1.3, -0.7, -TH)),
    ((1.3, 0.7, TH + 180), (-1.3, -0.7, TH + 180)),
    ((1.3, -0.7, 180 - TH), (-1.3, 0.7, 180 - TH)),
    ((1.3, 0.0, 180), (-1.3, 0.0, 180)),
    ((-1.3, 0.0, 0), (1.3, 0.0, 0)),
    ((0.0, -0.7, 90), (0.0, 0.7, 90)),
    ((0.0, 0.7, -90), (0.0, -0.7, -90)),
]
EXPECTED = {
    "scenario1-2": ([f"r{i}" for i in range(1, 3)], SCENARIO1[:2], 0),
    "scenario1-4": ([f"r{i}" for i in range(1, 5)], SCENARIO1[:4], 0),
    "scenario1-8": ([f"r{i}" for i in range(1, 9)], SCENARIO1, 0),
    "scenario2": (["A", "B"], [((-1.3, -0.35, 0), (1.3, -0.35, 0)),
                               ((1.3, -0.35, 180), (-1.3, -0.35, 180))], 3),
    "scenario3": (["r1", "r2", "r3", "r4"], [((-1.3, -0.7, -15), (1.3, 0.7, 15)),
                                             ((-1.3, 0.7, 0), (1.3, -0.7, -30)),
                                             ((1.3, 0.7, 195), (-1.3, -0.7, 165)),
                                             ((1.3, -0.7, 150), (-1.3, 0.7, 180))], 8),
}
SCENARIO3_POLYGONS = [
    [(-1.16, 0.13), (-0.87, 0.03), (-1.28, -0.39), (-1.41, -0.26)],
    [(-0.58, -0.14), (-0.98, -0.37), (-0.85, -0.62)],
    [(-0.21, 0.73), (-0.37, 0.57), (-0.13, 0.39)],
    [(0.30, 0.72), (0.78, 0.85), (0.88, 0.65), (0.24, 0.52)],
    [(0.37, 0.23), (0.89, 0.39), (0.765, 0.04)],
    [(1.15, 0.40), (1.385, 0.04), (1.33, -0.21), (0.90, 0.06), (0.85, 0.19)],
    [(0.59, 0.09), (0.93, -0.46), (0.75, -0.43), (0.40, -0.17)],
    [(0.31, -0.11), (0.31, -0.66), (-0.07, -0.57)],
]


def _deg_pose(pose):
    return (pose[0], pose[1], math.radians(pose[2]))


def test_builtin_names():
    assert builtin_names() == ["scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3"]
    for name in builtin_names():
        assert builtin_path(name).is_file()
        assert builtin_path(name).suffix == ".toml"


@pytest.mark.parametrize("name", list(EXPECTED))
def test_builtin_loads(name):
    ids, poses, n_obstacles = EXPECTED[name]
    s = load_scenario(name)
    assert isinstance(s, Scenario)
    assert s.name == name
    assert s.robot_ids == tuple(ids)
    assert len(s.obstacles) == n_obstacles
    assert (s.workspace.xmin, s.workspace.ymin, s.workspace.xmax, s.workspace.ymax) == (-1.6, -1.0, 1.6, 1.0)
    assert s.planner == PlannerConfig()
    for robot, (start, goal) in zip(s.robots, poses):
        assert robot.start == pytest.approx(_deg_pose(start), abs=1e-12)
        assert robot.goal == pytest.approx(_deg_pose(goal), abs=1e-12)
        assert (robot.radius, robot.safety_radius, robot.omega_max) == (0.055, 0.1075, 0.8)
        assert (robot.v_pref, robot.v_min, robot.v_max) == (0.1, 0.05, 0.1)
    assert load_scenario(builtin_path(name)) == s


def test_builtin_obstacles():
    s2 = load_scenario("scenario2")
    boxes = [(min(x for x, _ in p), max(x for x, _ in p), min(y for _, y in p), max(y for _, y in p))
             for p in s2.obstacles]
    assert boxes == [(-1.6, 1.6, -0.2, 1.0), (-1.6, -0.4, -1.0, -0.5), (0.4, 1.6, -1.0, -0.5)]
    s3 = load_scenario("scenario3")
    assert [list(p) for p in s3.obstacles] == SCENARIO3_POLYGONS


def test_builtin_headings_written_in_radians():
    text = builtin_path("scenario1-2").read_text()
    assert "0.4939413689195" in text  # atan2(1.4, 2.6) with >= 12 significant digits


# --------------------------------------------------------------------------- loading


def _base() -> dict:
    """A small valid scenario used as the starting point of the refusal tests."""
    return {
        "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
        "robot_defaults": {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8,
                           "v_pref": 0.1, "v_min": 0.05, "v_max": 0.1},
        "obstacles": [{"polygon": [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]}],
        "robots": [
            {"id": "a", "start": [-1.0, -0.5, 0.0], "goal": [1.0, 0.5, 0.0]},
            {"id": "b", "start": [-1.0, 0.5, 0.0], "goal": [1.0, -0.5, 0.0]},
        ],
        "planner": {},
    }


def test_base_is_valid():
    s = scenario_from_dict(_base())
    assert s.robot_ids == ("a", "b")
    assert s.name == "unnamed"
    assert s.obstacles == (((-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)),)


def _write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.write_text(text)
    return path


def test_toml_and_json_equal(tmp_path):
    for name in builtin_names():
        data = tomllib.loads(builtin_path(name).read_text())
        json_path = _write(tmp_path, f"{name}.json", json.dumps(data))
        assert load_scenario(json_path) == load_scenario(name)


def test_toml_and_json_equal_handwritten(tmp_path):
    toml_text = """
[workspace]
xmin = -1
ymin = -1
xmax = 1
ymax = 1
[robot_defaults]
v_pref = 0.08
[[robots]]
id = "blue"
start = [-0.5, 0, 0]
goal = [0.5, 0, 0]
[planner]
degree = 5
alpha1 = 2
schedule = "parallel"
"""
    data = tomllib.loads(toml_text)
    a = load_scenario(_write(tmp_path, "same.toml", toml_text))
    b = load_scenario(_write(tmp_path, "same.json", json.dumps(data, indent=1)))
    assert a == b
    assert a.name == "same"  # default: the file's stem
    assert a.planner.degree == 5 and a.planner.alpha1 == 2.0 and a.planner.schedule == "parallel"
    assert isinstance(a.robots[0].start[0], float)


def test_name_from_file_overrides_stem(tmp_path):
    data = _base()
    data["name"] = "corridor"
    assert load_scenario(_write(tmp_path, "x.json", json.dumps(data))).name == "corridor"
    del data["name"]
    assert load_scenario(_write(tmp_path, "my-scenario.json", json.dumps(data))).name == "my-scenario"


def test_defaults_merge_and_override():
    data = _base()
    data["robot_defaults"] = {"radius": 0.05, "v_max": 0.2, "v_pref": 0.15}
    data["robots"][1].update(radius=0.06, v_pref=0.12)
    a, b = scenario_from_dict(data).robots
    default = Robot("x", (0, 0, 0), (0, 0, 0))
    assert (a.radius, a.v_max, a.v_pref) == (0.05, 0.2, 0.15)
    assert (b.radius, b.v_max, b.v_pref) == (0.06, 0.2, 0.12)
    # absent from both: the Robot dataclass default
    assert (a.safety_radius, a.omega_max, a.v_min) == (default.safety_radius, default.omega_max, default.v_min)


def test_no_defaults_table_uses_dataclass_defaults():
    data = _base()
    del data["robot_defaults"], data["planner"], data["obstacles"]
    s = scenario_from_dict(data)
    assert s.robots[0] == Robot("a", (-1.0, -0.5, 0.0), (1.0, 0.5, 0.0))
    assert s.obstacles == ()


def test_round_trip_through_to_dict():
    for name in builtin_names():
        s = load_scenario(name)
        assert scenario_from_dict(json.loads(json.dumps(s.to_dict()))) == s


def test_closed_ring_accepted():
    data = _base()
    data["obstacles"][0]["polygon"].append([-0.2, -0.2])
    assert len(scenario_from_dict(data).obstacles[0]) == 4


def test_pose_exactly_rho_from_wall_accepted():
    data = _base()
    data["robots"][0]["start"] = [-1.6 + 0.1075, -0.5, 0.0]
    scenario_from_dict(data)


def test_error_message_and_pickle():
    e = ScenarioError("s.toml", "robots[2].start", "bad")
    assert isinstance(e, ValueError)
    assert str(e) == "s.toml: robots[2].start: bad"
    e2 = pickle.loads(pickle.dumps(e))
    assert (e2.file, e2.field, e2.reason) == (e.file, e.field, e.reason)


# --------------------------------------------------------------------------- refusals


def _set(path, value):
    """A mutation that sets data[path...] = value (path: keys and list indices)."""
    def apply(d):
        for key in path[:-1]:
            d = d[key]
        d[path[-1]] = value
    return apply


def _del(path):
    def apply(d):
        for key in path[:-1]:
            d = d[key]
        del d[path[-1]]
    return apply


def _both(*mutations):
    def apply(d):
        for m in mutations:
            m(d)
    return apply


NAN, INF = float("nan"), float("inf")
BOWTIE = [[-0.2, -0.2], [0.2, 0.2], [0.2, -0.2], [-0.2, 0.2]]

REFUSALS = [
    # unknown keys
    ("unknown-top", _set(["colour"], 1), "colour"),
    ("unknown-workspace", _set(["workspace", "zmin"], 0), "workspace.zmin"),
    ("unknown-defaults", _set(["robot_defaults", "mass"], 1.0), "robot_defaults.mass"),
    ("id-in-defaults", _set(["robot_defaults", "id"], "x"), "robot_defaults.id"),
    ("unknown-robot", _set(["robots", 1, "colour"], "red"), "robots[1].colour"),
    ("unknown-obstacle", _set(["obstacles", 0, "height"], 1.0), "obstacles[0].height"),
    ("unknown-planner", _set(["planner", "generations"], 5), "planner.generations"),
    # missing fields
    ("missing-workspace", _del(["workspace"]), "workspace"),
    ("missing-xmax", _del(["workspace", "xmax"]), "workspace.xmax"),
    ("missing-robots", _del(["robots"]), "robots"),
    ("missing-id", _del(["robots", 1, "id"]), "robots[1].id"),
    ("missing-start", _del(["robots", 0, "start"]), "robots[0].start"),
    ("missing-goal", _del(["robots", 1, "goal"]), "robots[1].goal"),
    ("missing-polygon", _del(["obstacles", 0, "polygon"]), "obstacles[0].polygon"),
    ("empty-robots", _set(["robots"], []), "robots"),
    # wrong types
    ("top-not-table", _set(["workspace"], [1, 2, 3, 4]), "workspace"),
    ("name-not-string", _set(["name"], 3), "name"),
    ("name-empty", _set(["name"], " "), "name"),
    ("xmin-string", _set(["workspace", "xmin"], "-1.6"), "workspace.xmin"),
    ("xmin-bool", _set(["workspace", "xmin"], False), "workspace.xmin"),
    ("radius-bool", _set(["robot_defaults", "radius"], True), "robot_defaults.radius"),
    ("v-max-null", _set(["robots", 0, "v_max"], None), "robots[0].v_max"),
    ("start-bool", _set(["robots", 0, "start", 1], True), "robots[0].start[1]"),
    ("robots-not-list", _set(["robots"], {"id": "a"}), "robots"),
    ("robot-not-table", _set(["robots", 1], "b"), "robots[1]"),
    ("obstacles-not-list", _set(["obstacles"], "box"), "obstacles"),
    ("id-not-string", _set(["robots", 0, "id"], 7), "robots[0].id"),
    ("degree-float", _set(["planner", "degree"], 3.0), "planner.degree"),
    ("degree-bool", _set(["planner", "degree"], True), "planner.degree"),
    ("seed-string", _set(["planner", "seed"], "1"), "planner.seed"),
    ("alpha1-string", _set(["planner", "alpha1"], "x"), "planner.alpha1"),
    ("schedule-int", _set(["planner", "schedule"], 1), "planner.schedule"),
    ("huge-int-as-float", _set(["workspace", "xmax"], 10**400), "workspace.xmax"),
    # NaN / inf
    ("xmin-nan", _set(["workspace", "xmin"], NAN), "workspace.xmin"),
    ("goal-inf", _set(["robots", 0, "goal", 2], INF), "robots[0].goal[2]"),
    ("v-max-nan", _set(["robot_defaults", "v_max"], NAN), "robot_defaults.v_max"),
    ("vertex-nan", _set(["obstacles", 0, "polygon", 1, 0], NAN), "obstacles[0].polygon[1][0]"),
    ("alpha1-inf", _set(["planner", "alpha1"], INF), "planner.alpha1"),
    # workspace bounds
    ("xmin-ge-xmax", _set(["workspace", "xmin"], 1.6), "workspace.xmin"),
    ("ymin-ge-ymax", _set(["workspace", "ymin"], 2.0), "workspace.ymin"),
    # robot parameters
    *[(f"{k}-zero-default", _set(["robot_defaults", k], 0.0), f"robot_defaults.{k}")
      for k in ROBOT_DEFAULT_FIELDS],
    *[(f"{k}-negative-robot", _set(["robots", 1, k], -0.1), f"robots[1].{k}")
      for k in ROBOT_DEFAULT_FIELDS],
    ("vmin-gt-vmax-defaults", _set(["robot_defaults", "v_min"], 0.2), "robot_defaults.v_min"),
    ("vmin-gt-vmax-robot", _both(_set(["robots", 1, "v_min"], 0.09), _set(["robots", 1, "v_max"], 0.08)),
     "robots[1].v_min"),
    ("vpref-above", _set(["robots", 0, "v_pref"], 0.2), "robots[0].v_pref"),
    ("vpref-below", _set(["robot_defaults", "v_pref"], 0.01), "robot_defaults.v_pref"),
    ("safety-lt-radius", _set(["robots", 0, "safety_radius"], 0.05), "robots[0].safety_radius"),
    # ids
    ("id-space", _set(["robots", 0, "id"], "a b"), "robots[0].id"),
    ("id-empty", _set(["robots", 0, "id"], ""), "robots[0].id"),
    ("id-unicode", _set(["robots", 0, "id"], "é"), "robots[0].id"),
    ("id-newline", _set(["robots", 0, "id"], "a\n"), "robots[0].id"),
    ("id-duplicate", _set(["robots", 1, "id"], "a"), "robots[1].id"),
    # poses
    ("start-2", _set(["robots", 0, "start"], [-1.0, -0.5]), "robots[0].start"),
    ("goal-4", _set(["robots", 1, "goal"], [1.0, -0.5, 0.0, 0.0]), "robots[1].goal"),
    ("start-string", _set(["robots", 0, "start"], "origin"), "robots[0].start"),
    # polygons
    ("polygon-2", _set(["obstacles", 0, "polygon"], [[0, 0], [0.1, 0]]), "obstacles[0].polygon"),
    ("polygon-closed-2", _set(["obstacles", 0, "polygon"], [[0, 0], [0.1, 0], [0, 0]]), "obstacles[0].polygon"),
    ("polygon-not-list", _set(["obstacles", 0, "polygon"], 4), "obstacles[0].polygon"),
    ("vertex-3d", _set(["obstacles", 0, "polygon", 2], [0.2, 0.2, 0.0]), "obstacles[0].polygon[2]"),
    ("bowtie", _set(["obstacles", 0, "polygon"], BOWTIE), "obstacles[0].polygon"),
    ("collinear", _set(["obstacles", 0, "polygon"], [[0, 0], [0.1, 0], [0.2, 0]]), "obstacles[0].polygon"),
    ("repeated-vertex", _set(["obstacles", 0, "polygon", 2], [0.2, -0.2]), "obstacles[0].polygon[2]"),
    # clearance from walls and obstacles
    ("start-outside", _set(["robots", 0, "start"], [-2.0, -0.5, 0.0]), "robots[0].start"),
    ("start-near-wall", _set(["robots", 0, "start"], [-1.5, -0.5, 0.0]), "robots[0].start"),
    ("goal-near-top", _set(["robots", 1, "goal"], [1.0, 0.95, 0.0]), "robots[1].goal"),
    ("goal-near-obstacle", _set(["robots", 1, "goal"], [0.3, 0.0, 0.0]), "robots[1].goal"),
    ("start-inside-obstacle", _set(["robots", 0, "start"], [0.0, 0.0, 0.0]), "robots[0].start"),
    ("big-rho-near-wall", _set(["robots", 0, "safety_radius"], 0.7), "robots[0].start"),
    # separation
    ("starts-close", _set(["robots", 1, "start"], [-1.0, -0.3, 0.0]), "robots[1].start"),
    ("goals-close", _set(["robots", 1, "goal"], [1.0, 0.3, 0.0]), "robots[1].goal"),
    # planner
    ("degree-0", _set(["planner", "degree"], 0), "planner.degree"),
    ("free-points-0", _set(["planner", "free_points"], 0), "planner.free_points"),
    ("samples-9", _set(["planner", "samples"], 9), "planner.samples"),
    ("time-step-0", _set(["planner", "time_step"], 0.0), "planner.time_step"),
    ("epochs-0", _set(["planner", "epochs"], 0), "planner.epochs"),
    ("evaluations-0", _set(["planner", "evaluations"], 0), "planner.evaluations"),
    ("population-factor-0", _set(["planner", "population_factor"], 0), "planner.population_factor"),
    ("seed-negative", _set(["planner", "seed"], -1), "planner.seed"),
    ("schedule-bad", _set(["planner", "schedule"], "star"), "planner.schedule"),
    ("alpha2-negative", _set(["planner", "alpha2"], -1.0), "planner.alpha2"),
    ("displacement-zero", _set(["planner", "displacement_bound"], 0.0), "planner.displacement_bound"),
    ("weights-crossed", _set(["planner", "weight_min"], 6.0), "planner.weight_min"),
    ("curvature-margin-1", _set(["planner", "curvature_margin"], 1.0), "planner.curvature_margin"),
    ("epsilon-level-1", _set(["planner", "epsilon_level"], 1.0), "planner.epsilon_level"),
    ("epsilon-cost-cap-0", _set(["planner", "epsilon_cost_cap"], 0.0), "planner.epsilon_cost_cap"),
    ("planner-not-table", _set(["planner"], [1]), "planner"),
]


@pytest.mark.parametrize("mutate, field", [r[1:] for r in REFUSALS], ids=[r[0] for r in REFUSALS])
def test_refusal(mutate, field):
    data = _base()
    mutate(data)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, file="test.toml")
    assert info.value.field == field, str(info.value)
    assert info.value.file == "test.toml"
    assert str(info.value).startswith(f"test.toml: {field}: ")
    assert info.value.reason


def test_not_a_dict():
    with pytest.raises(ScenarioError):
        scenario_from_dict([1, 2])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "name, content",
    [
        ("bad.toml", "[workspace\nxmin = "),
        ("bad.json", "{\"workspace\": "),
        ("array.json", "[1, 2, 3]"),
        ("deep.json", "[" * 100_000),
        ("binary.toml", b"\xff\xfe\x00garbage"),
        ("scenario.yaml", "workspace: {}"),
    ],
)
def test_unreadable_files(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.file == str(path)
    assert info.value.field in ("<file>", "<root>")


def test_missing_file_and_unknown_name(tmp_path):
    for source in (tmp_path / "nope.toml", tmp_path / "nope.json", "scenario9", tmp_path):
        with pytest.raises(ScenarioError) as info:
            load_scenario(source)
        assert info.value.field == "<file>"


def test_file_errors_name_the_file(tmp_path):
    data = _base()
    data["robots"][0]["start"] = [0.0, 0.0, 0.0]
    path = _write(tmp_path, "inside.json", json.dumps(data))
    with pytest.raises(ScenarioError, match=r"inside\.json: robots\[0\]\.start: .*obstacles\[0\]"):
        load_scenario(path)


# --------------------------------------------------------------------------- robustness

BASES = [tomllib.loads(builtin_path(n).read_text()) for n in builtin_names()] + [_base()]

_scalars = (
    st.none() | st.booleans() | st.integers() | st.integers(min_value=10**300, max_value=10**400)
    | st.floats() | st.floats(min_value=-2, max_value=2) | st.text(max_size=6)
    | st.sampled_from(["ring", "parallel", "r1", "A", "a b", ""])
)
_junk = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=5)
    | st.dictionaries(st.sampled_from(["id", "start", "polygon", "xmin", "degree", "x"]) | st.text(max_size=4),
                      inner, max_size=3),
    max_leaves=10,
)


def _slots(node, out=None):
    """Every (container, key) pair of a nested document."""
    out = [] if out is None else out
    if isinstance(node, dict):
        for key, value in node.items():
            out.append((node, key))
            _slots(value, out)
    elif isinstance(node, list):
        for index, value in enumerate(node):
            out.append((node, index))
            _slots(value, out)
    return out


def _mutate(data, doc):
    for _ in range(data.draw(st.integers(1, 4), label="n")):
        slots = _slots(doc)
        if not slots:
            break
        container, key = data.draw(st.sampled_from(slots), label="slot")
        op = data.draw(st.sampled_from(["delete", "junk", "extra", "nudge"]), label="op")
        if op == "delete":
            del container[key]
        elif op == "junk":
            container[key] = data.draw(_junk, label="junk")
        elif op == "nudge" and isinstance(container[key], float):
            container[key] = container[key] + data.draw(st.floats(-1, 1), label="delta")
        elif isinstance(container[key], dict):
            container[key][data.draw(st.text(max_size=6), label="newkey")] = data.draw(_junk)
        elif isinstance(container[key], list):
            container[key].append(data.draw(_junk, label="item"))
    return doc


def _load_or_refuse(fn, *args):
    try:
        result = fn(*args)
    except ScenarioError as exc:
        assert str(exc).count(": ") >= 2
        return None
    assert isinstance(result, Scenario)
    return result


FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(data=st.data())
def test_mutated_dicts_load_or_refuse(data):
    doc = copy.deepcopy(data.draw(st.sampled_from(BASES), label="base"))
    _load_or_refuse(scenario_from_dict, _mutate(data, doc))


@FAST
@given(data=st.data())
def test_mutated_files_load_or_refuse(data):
    doc = _mutate(data, copy.deepcopy(data.draw(st.sampled_from(BASES), label="base")))
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "mutated.json"
        path.write_text(json.dumps(doc))
        _load_or_refuse(load_scenario, path)


@FAST
@given(content=st.binary(max_size=200) | st.text(max_size=200).map(str.encode),
       suffix=st.sampled_from([".toml", ".json"]))
def test_random_file_content_is_refused(content, suffix):
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / f"junk{suffix}"
        path.write_bytes(content)
        _load_or_refuse(load_scenario, path)


@FAST
@given(text=st.text(alphabet="[]=\"'.,{}#\n abcdefgilmnoprstwxy0123456789-_", max_size=120))
def test_toml_like_text_is_refused_or_loaded(text):
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "junk.toml"
        path.write_text(text)
        _load_or_refuse(load_scenario, path)


def test_planner_spec_covers_every_field():
    # every PlannerConfig field is accepted with its own default value
    data = _base()
    data["planner"] = PlannerConfig().to_dict()
    assert scenario_from_dict(data).planner == PlannerConfig()
    assert set(data["planner"]) == set(PLANNER_FIELDS)
