"""Plain, immutable descriptions of a planning problem: workspace, obstacles, robots, settings.

Loading and validating them from files lives in `common.world.scenario`; everything else in the
project takes these objects as already valid.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from common.world.occupancy import OccupancyGrid

Pose = tuple[float, float, float]  # x, y, heading (rad)
Point = tuple[float, float]


@dataclass(frozen=True)
class Workspace:
    xmin: float
    ymin: float
    xmax: float
    ymax: float

    @property
    def width(self) -> float:
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        return self.ymax - self.ymin


@dataclass(frozen=True)
class Robot:
    id: str
    start: Pose
    goal: Pose
    radius: float = 0.055
    safety_radius: float = 0.1075
    omega_max: float = 0.8
    v_pref: float = 0.1
    v_min: float = 0.05
    v_max: float = 0.1
    ros_namespace: str | None = None   # ROS 2 output: topics under it (default: /<id>)
    # Acceleration limits of the base (optional: absent, commands may jump as they always did).
    # With a_max the plan's timing ramps the speed at departure and arrival
    # (common.plans.ramp) and the trackers ramp their commands; docs/tracking.md.
    a_max: float | None = None       # m/s^2, linear
    alpha_max: float | None = None   # rad/s^2, angular
    # The motion model (common.world.motion): "unicycle", the paper's forward-only robot, or
    # "diff-drive", which may also turn on the spot and, with `reverse`, drive backwards (at
    # most v_reverse_max, default v_max).
    model: str = "unicycle"
    reverse: bool = False
    v_reverse_max: float | None = None   # m/s


# Robot fields that may appear in [robot_defaults] and be overridden per robot.
ROBOT_DEFAULT_FIELDS = ("radius", "safety_radius", "omega_max", "v_pref", "v_min", "v_max")
# Optional robot fields that may appear there too: absent means no limit (None).
ROBOT_OPTIONAL_FIELDS = ("a_max", "alpha_max", "v_reverse_max")
# The motion model's fields there: a name and a switch, written only where not the default.
ROBOT_MODEL_FIELDS = ("model", "reverse")
MOTION_MODELS = ("unicycle", "diff-drive")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner. Paper values by default (its section IV; docs/method.md)."""

    degree: int = 3                  # NURBS degree k
    free_points: int = 4             # N_pfree
    free_points_max: int = 12        # a robot whose route seeds all cut into obstacles with
    #                                  free_points gets more, up to this many
    free_points_of: tuple[tuple[str, int], ...] = ()   # (robot id, count) where it got more
    #                                  (the coordinator's choice: common.planner.seeding.free_points)
    samples: int = 150               # samples along each curve for h0 / h1
    time_step: float = 0.1           # s between instants of the temporal check h2
    epochs: int = 20                 # MaxEpochs
    evaluations: int = 1000          # fitness evaluations per LSHADE-COP run
    population_factor: int = 9       # initial population = factor * D
    alpha1: float = 1.0              # weight of travel time
    alpha2: float = 1.0              # weight of (v - v_pref)^2
    seed: int = 1
    schedule: str = "ring"           # "ring" (paper) or "parallel"
    displacement_bound: float = 0.5  # |dx|, |dy| of a free point per epoch, metres
    weight_min: float = 0.2
    weight_max: float = 5.0
    curvature_margin: float = 0.02   # plan kappa <= (1 - margin) * kappa_max
    separation_margin: float = 0.002  # extra metres kept beyond rho in every distance check
    reinit_sigma: float = 0.15       # explicit memory: spread around the best, fraction of range
    reinit_uniform: float = 0.5      # explicit memory: fraction of smooth lateral detours
    initial_spread: float = 3.0      # epoch 0: detours reach this many displacement bounds
    reinit_restart: float = 0.3      # fraction of the detours bent around the base route, not the best
    restart_spread: float = 3.0      # epochs >= 1: displacement box is this many displacement bounds
    clearance_weight: float = 10.0   # with obstacles: agents rank candidates by W*h0 + h1 + h2
    epsilon_level: float = 0.5       # epoch 1: a violation within this fraction of the accepted
    epsilon_epochs: int = 2          # curve's ranks as feasible; the fraction falls to 0 after these
    epsilon_pairwise: bool = True    # within epsilon means: against each other robot, not in sum
    epsilon_cost_cap: float = 2.0    # in those epochs a step may add at most this much cost (s);
    #                                  epsilon_level 0 turns both off
    extra_epochs: int = 20           # epochs run after `epochs` while the plan fails the dense
    #                                  check (a plan that passes it by then is unchanged)
    extra_budget: float = 3.0        # evaluations of an extra epoch, x `evaluations`
    extra_restart: float = 1.0       # in the extra epochs, this fraction of the detour rows
    #                                  restarts from a base route (`reinit_restart` before)
    departures: bool = True          # a departure time per robot (waiting at its start) as a
    #                                  decision variable (ScenarioGeometry.departure_max)
    seed_plan: bool = True           # epoch 0 against a joint route/speed/departure plan
    #                                  (common.planner.seeding.seed_plan); false: each robot alone (the paper's)
    turning_ends: bool = True        # a pose without straight room ahead (behind a goal) gets
    #                                  orientation points on a quarter turn (common.planner.seeding.pose_ends)
    fallback: bool = True            # a run whose plan fails the dense check ends with the
    #                                  certificate's one-robot-at-a-time plan, if it passes
    #                                  (common.planner.fallback.sequential_plan)
    holds: tuple[tuple[str, float], ...] = ()   # (robot id, s) a robot stands at its start
    #                                  before it may depart: its turn on the spot (the problem
    #                                  definition's choice: common.planner.definition)
    clamped_knots: bool = True       # one copy of each pose and a clamped knot vector, so that a
    #                                  path can turn from its first point; false: the paper's
    #                                  k + 1 copies on fully uniform knots (common.curves.nurbs)

    @property
    def dimension(self) -> int:
        return 3 * self.free_points + 1

    def free_points_for(self, robot_id: str) -> int:
        """The free points of robot `robot_id`'s path: `free_points` unless it got more."""
        return dict(self.free_points_of).get(robot_id, self.free_points)

    def hold_for(self, robot_id: str) -> float:
        """The seconds robot `robot_id` stands at its start before its earliest departure."""
        return dict(self.holds).get(robot_id, 0.0)

    def n_control_for(self, robot_id: str) -> int:
        return 2 * (self.pose_copies + 2) + self.free_points_for(robot_id)

    def population_for(self, robot_id: str) -> int:
        return self.population_factor * (3 * self.free_points_for(robot_id) + 1)

    @property
    def pose_copies(self) -> int:
        """Copies of each pose among a path's control points: 1 on clamped knots, k + 1 on the
        fully uniform ones (the paper's eq. 4)."""
        return 1 if self.clamped_knots else self.degree + 1

    @property
    def n_control(self) -> int:
        """Control points per path: the poses' copies, two orientation points per end, the
        free points."""
        return 2 * (self.pose_copies + 2) + self.free_points

    @property
    def population(self) -> int:
        return self.population_factor * self.dimension

    def with_overrides(self, **changes: Any) -> "PlannerConfig":
        known = {f.name for f in fields(self)}
        return replace(self, **{k: v for k, v in changes.items() if k in known and v is not None})

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["free_points_of"] = dict(self.free_points_of)
        if self.holds:
            out["holds"] = dict(self.holds)
        else:   # absent unless a robot turns on the spot: plans of the paper's model unchanged
            del out["holds"]
        return out


PLANNER_FIELDS = tuple(f.name for f in fields(PlannerConfig))


@dataclass(frozen=True)
class Scenario:
    name: str
    workspace: Workspace
    obstacles: tuple[tuple[Point, ...], ...]
    robots: tuple[Robot, ...]
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    grid: OccupancyGrid | None = None   # a map's cells, besides the polygons

    @property
    def has_obstacles(self) -> bool:
        return bool(self.obstacles) or self.grid is not None

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return tuple(r.id for r in self.robots)

    def robot_index(self, robot_id: str) -> int:
        return self.robot_ids.index(robot_id)

    def with_planner(self, **changes: Any) -> "Scenario":
        return replace(self, planner=self.planner.with_overrides(**changes))

    def to_dict(self) -> dict[str, Any]:
        """The scenario as planned, robot_defaults merged into every robot (docs/formats.md, plan files)."""
        return {
            "name": self.name,
            "workspace": asdict(self.workspace),
            "obstacles": [{"polygon": [list(p) for p in poly]} for poly in self.obstacles]
            + ([self.grid.to_document()] if self.grid is not None else []),
            "robots": [_robot_dict(r) for r in self.robots],
            "planner": self.planner.to_dict(),
        }


def _robot_dict(r: Robot) -> dict[str, Any]:
    out = {**asdict(r), "start": list(r.start), "goal": list(r.goal)}
    for optional in ("ros_namespace", *ROBOT_OPTIONAL_FIELDS):   # absent unless given
        if out[optional] is None:
            del out[optional]
    if out["model"] == "unicycle":   # the paper's robot: its files and plans as they were
        del out["model"]
    if not out["reverse"]:
        del out["reverse"]
    return out
