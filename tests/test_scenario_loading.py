"""Scenario loading from dicts and files: TOML and JSON alike, defaults, names, and files that
cannot be read (common.world.scenario; the format: docs/formats.md)."""
from __future__ import annotations

import json
import pickle
import sys
import tomllib
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.world.model import PLANNER_FIELDS, PlannerConfig, Robot  # noqa: E402
from common.world.scenario import (  # noqa: E402
    ScenarioError,
    builtin_names,
    builtin_path,
    load_scenario,
    scenario_from_dict,
)
from helpers import base_scenario_dict  # noqa: E402


def test_base_is_valid():
    s = scenario_from_dict(base_scenario_dict())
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
    data = base_scenario_dict()
    data["name"] = "corridor"
    assert load_scenario(_write(tmp_path, "x.json", json.dumps(data))).name == "corridor"
    del data["name"]
    assert load_scenario(_write(tmp_path, "my-scenario.json", json.dumps(data))).name == "my-scenario"


def test_defaults_merge_and_override():
    data = base_scenario_dict()
    data["robot_defaults"] = {"radius": 0.05, "v_max": 0.2, "v_pref": 0.15}
    data["robots"][1].update(radius=0.06, v_pref=0.12)
    a, b = scenario_from_dict(data).robots
    default = Robot("x", (0, 0, 0), (0, 0, 0))
    assert (a.radius, a.v_max, a.v_pref) == (0.05, 0.2, 0.15)
    assert (b.radius, b.v_max, b.v_pref) == (0.06, 0.2, 0.12)
    # absent from both: the Robot dataclass default
    assert (a.safety_radius, a.omega_max, a.v_min) == (default.safety_radius, default.omega_max, default.v_min)


def test_no_defaults_table_uses_dataclass_defaults():
    data = base_scenario_dict()
    del data["robot_defaults"], data["planner"], data["obstacles"]
    s = scenario_from_dict(data)
    assert s.robots[0] == Robot("a", (-1.0, -0.5, 0.0), (1.0, 0.5, 0.0))
    assert s.obstacles == ()


def test_round_trip_through_to_dict():
    for name in builtin_names():
        s = load_scenario(name)
        assert scenario_from_dict(json.loads(json.dumps(s.to_dict()))) == s


def test_closed_ring_accepted():
    data = base_scenario_dict()
    data["obstacles"][0]["polygon"].append([-0.2, -0.2])
    assert len(scenario_from_dict(data).obstacles[0]) == 4


def test_pose_exactly_rho_from_wall_accepted():
    data = base_scenario_dict()
    data["robots"][0]["start"] = [-1.6 + 0.1075, -0.5, 0.0]
    scenario_from_dict(data)


def test_error_message_and_pickle():
    e = ScenarioError("s.toml", "robots[2].start", "bad")
    assert isinstance(e, ValueError)
    assert str(e) == "s.toml: robots[2].start: bad"
    e2 = pickle.loads(pickle.dumps(e))
    assert (e2.file, e2.field, e2.reason) == (e.file, e.field, e.reason)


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
    data = base_scenario_dict()
    data["robots"][0]["start"] = [0.0, 0.0, 0.0]
    path = _write(tmp_path, "inside.json", json.dumps(data))
    with pytest.raises(ScenarioError, match=r"inside\.json: robots\[0\]\.start: .*obstacles\[0\]"):
        load_scenario(path)


def test_planner_spec_covers_every_field():
    # every PlannerConfig field is accepted with its own default value
    data = base_scenario_dict()
    data["planner"] = PlannerConfig().to_dict()
    assert scenario_from_dict(data).planner == PlannerConfig()
    # `holds` is written only where a robot turns on the spot (plans of unicycles unchanged)
    assert set(data["planner"]) == set(PLANNER_FIELDS) - {"holds"}
    data["planner"]["holds"] = {"r1": 1.5}
    held = scenario_from_dict(data).planner
    assert held.hold_for("r1") == 1.5 and held.to_dict()["holds"] == {"r1": 1.5}
