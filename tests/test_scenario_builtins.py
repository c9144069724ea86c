"""The built-in scenarios load as the paper gives them (common.world.scenario; docs/method.md)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.world.model import PlannerConfig, Scenario  # noqa: E402
from common.world.scenario import builtin_names, builtin_path, load_scenario  # noqa: E402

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
