"""Each kind of hostile input issue #35 found gets one clear exit-2 line naming file, field and
reason (or, for `mapp validate`, an exit code of its own for an internal error). Cases that
once asked for tens of GB or never ended run in the capped worker of benchmarks/fuzz.py, so a
regression fails the test instead of exhausting the machine."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from benchmarks.fuzz import Faces
from common.importers.pgm import write_pgm
from common.world.scenario import builtin_path, scenario_from_dict
from coordinator.cli import EXIT_VALIDATE_INTERNAL, main
from helpers import plan_with_motions, reference_plan

pytestmark = pytest.mark.timeout(600)
RUN = ["--transport", "inprocess", "--no-track", "--no-figures", "--epochs", "1",
       "--evaluations", "20", "--extra-epochs", "0"]
BASE = builtin_path("scenario1-2").read_text()
START = "start = [-1.3, -0.7, 0.4939413689195812]"


@pytest.fixture(scope="module")
def faces():
    with Faces() as f:
        yield f


@pytest.fixture(scope="module")
def plan():
    return reference_plan("scenario1-2", 1, "ring", epochs=1, evaluations=100)


def refused(outcome, *words) -> str:
    """The case was refused with one line (exit 2) containing every word; that line."""
    assert outcome.problem() is None, outcome.problem()
    assert outcome.code == 2, (outcome.code, outcome.stderr)
    lines = [line for line in outcome.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in outcome.stderr, outcome.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def refused_here(capsys, argv, *words) -> str:
    """The same for a case run in this process (no risk to the machine)."""
    try:
        code = main(argv)
    except SystemExit as exc:   # argparse
        code = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and lines and "Traceback" not in err, (code, err)
    first = lines[-1] if lines[0].startswith("usage:") else lines[0]
    for word in words:
        assert word in first, (word, first)
    return first


def scenario(tmp_path, name, text) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


# --- memory without bound -------------------------------------------------------------------


def test_a_tiny_v_min_or_time_step_is_refused_naming_the_time_grid(faces, tmp_path):
    slow = BASE.replace("v_min = 0.05", "v_min = 1e-6").replace("v_pref = 0.1", "v_pref = 0.05")
    line = refused(faces.run(["run", scenario(tmp_path, "slow.toml", slow), *RUN]),
                   "robots[0].v_min", "v_min 1e-06 m/s", "time grid", "the limit is 1e7")
    assert "slow.toml" in line
    fine = BASE + "\n[planner]\ntime_step = 1e-6\n"
    refused(faces.run(["run", scenario(tmp_path, "fine.toml", fine), *RUN]),
            "planner.time_step", "time grid", "the limit is 1e7")


def test_a_plan_of_a_departure_of_1e7_s_is_refused_before_its_time_grid(faces, tmp_path, plan):
    plan = json.loads(json.dumps(plan))
    plan["robots"][0]["departure"] = 1e7
    path = tmp_path / "late.json"
    path.write_text(json.dumps(plan))
    refused(faces.run(["validate", str(path)]), "late.json", "dense check's time grid",
            "2e9 instants", "the limit is 2e8")


def test_a_plan_of_200000_control_points_is_refused(faces, tmp_path, plan):
    plan = json.loads(json.dumps(plan))
    n = 200_000
    entry = plan["robots"][0]
    entry["control_points"] = np.column_stack([np.linspace(-1.3, 1.3, n),
                                               np.linspace(-0.7, 0.7, n)]).tolist()
    entry["weights"] = [1.0] * n
    entry["knots"] = [0.0] * 3 + np.linspace(0, 1, n - 2).tolist() + [1.0] * 3
    path = tmp_path / "dense.json"
    path.write_text(json.dumps(plan))
    refused(faces.run(["validate", str(path)]), "robots[0].control_points",
            "200,000 control points", "the limit is 1,000")


# --- time without bound ---------------------------------------------------------------------


def test_an_obstacle_of_200000_vertices_is_refused_before_its_checks(faces, tmp_path):
    n = 200_000
    ring = ", ".join(f"[{0.3 * math.cos(2 * math.pi * k / n):.7f}, "
                     f"{0.3 * math.sin(2 * math.pi * k / n):.7f}]" for k in range(n))
    path = scenario(tmp_path, "round.json", json.dumps({
        "workspace": {"xmin": -1.6, "ymin": -1, "xmax": 1.6, "ymax": 1},
        "obstacles": [{"polygon": json.loads(f"[{ring}]")}],
        "robots": [{"id": "a", "start": [-1.3, -0.7, 0], "goal": [1.3, 0.7, 0]}]}))
    refused(faces.run(["run", path, *RUN]), "obstacles[0].polygon", "200,000 vertices",
            "the limit is 100,000")


def test_a_checkerboard_map_is_refused_before_its_union(faces, tmp_path):
    board = (np.add.outer(np.arange(400), np.arange(400)) % 2 * 254).astype(np.uint8)
    write_pgm(tmp_path / "board.pgm", board)
    (tmp_path / "board.yaml").write_text("image: board.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                         "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "team.toml").write_text('[[robots]]\nid = "a"\nstart = [1, 1, 0]\n'
                                        'goal = [2, 2, 0]\n')
    # traced as polygons (as grids the cells are used as they are: no outline to trace)
    refused(faces.run(["import", "rosmap", str(tmp_path / "board.yaml"), "--robots",
                       str(tmp_path / "team.toml"), "--cells", "polygons",
                       "-o", str(tmp_path / "b.toml")]),
            "board.yaml", "320,000 cell edges", "the limit is 100,000")


def test_a_fifo_a_device_and_a_folder_are_refused_before_they_are_read(faces, tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    refused(faces.run(["run", str(fifo), *RUN]), "pipe.toml", "FIFO")
    refused(faces.run(["validate", str(fifo)]), "FIFO")
    (tmp_path / "zero.yaml").write_text("image: /dev/zero\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "team.toml").write_text('[[robots]]\nid = "a"\nstart = [1, 1, 0]\n'
                                        'goal = [2, 2, 0]\n')
    refused(faces.run(["import", "rosmap", str(tmp_path / "zero.yaml"), "--robots",
                       str(tmp_path / "team.toml"), "-o", str(tmp_path / "z.toml")]),
            "/dev/zero", "a device")
    folder = tmp_path / "folder.json"
    folder.mkdir()
    refused(faces.run(["validate", str(folder)]), "a folder")


def test_files_beyond_their_size_limit_are_refused_unread(faces, tmp_path, monkeypatch):
    path = tmp_path / "big.toml"
    path.write_text(BASE + "\n" + "# padding\n" * 2000)
    monkeypatch.setenv("MAPP_LIMITS", "scenario_file_bytes=10000")
    with Faces() as limited:   # a worker started with the lowered limit
        refused(limited.run(["run", str(path), *RUN]), "big.toml", "bytes",
                "the limit is 10,000")


# --- tracebacks -----------------------------------------------------------------------------


@pytest.mark.parametrize("setting, words", [
    ("displacement_bound = 1e300", ("planner.displacement_bound", "extent")),
    ("initial_spread = 1e300", ("planner.initial_spread", "extent")),
])
def test_huge_planner_settings_are_refused(capsys, tmp_path, setting, words):
    path = scenario(tmp_path, "huge.toml", BASE + f"\n[planner]\n{setting}\n")
    refused_here(capsys, ["run", path, *RUN], *words)


def test_200_robots_in_a_60_m_arena_are_accepted_without_the_seed_plan(tmp_path):
    from common.planner import sizes
    from common.planner.seeding import seed_plan
    from common.world.scenario import load_scenario
    robots = "\n".join(
        f'[[robots]]\nid = "r{k}"\nstart = [{-29 + k % 20 * 3.0}, {-29 + k // 20 * 3.0}, 0.0]\n'
        f'goal = [{29 - k % 20 * 3.0}, {29 - k // 20 * 3.0}, 3.14159]\n' for k in range(200))
    s = load_scenario(scenario(tmp_path, "crowd.toml", "[workspace]\nxmin = -30\nymin = -30\n"
                                                       "xmax = 30\nymax = 30\n" + robots))
    sizes.check_run(s, "crowd.toml")   # the planner's own tables fit
    note = seed_plan.seed_plan_skipped(s)  # its seed plan would not: left out, with a note
    assert note and "seed_plan" in note and "the limit is 2e7" in note


def test_a_list_where_a_db_cbs_name_belongs_is_refused(capsys, tmp_path):
    path = scenario(tmp_path, "list.yaml", "environment:\n  min: [0, 0]\n  max: [5, 5]\n"
                    "robots:\n  - type: [unicycle_first_order_0]\n    start: [1, 1, 0]\n"
                    "    goal: [4, 4, 0]\n")
    refused_here(capsys, ["import", "dbcbs", path, "-o", str(tmp_path / "o.toml")],
                 "robots[0].type", "robot type's name", "a list")


@pytest.mark.parametrize("name, text, field", [
    ("digits.toml", BASE.replace("v_max = 0.1", f"v_max = {'9' * 400}"), "robot_defaults.v_max"),
    ("digits.json", '{"workspace": {"xmin": -1, "ymin": -1, "xmax": %s, "ymax": 1}, '
                    '"robots": []}' % ("9" * 400), "workspace.xmax"),
    ("digits.yaml", f"environment:\n  min: [0, 0]\n  max: [{'9' * 400}, 5]\nrobots: []\n",
     "environment.max[0]"),
])
def test_400_digit_integers_are_refused(capsys, tmp_path, name, text, field):
    path = scenario(tmp_path, name, text)
    argv = (["import", "dbcbs", path, "-o", str(tmp_path / "o.toml")] if name.endswith("yaml")
            else ["run", path, *RUN])
    refused_here(capsys, argv, field, "401 digits", "the limit is 19 digits")


def test_a_plan_with_a_400_digit_degree_is_refused(capsys, tmp_path, plan):
    path = tmp_path / "degree.json"
    path.write_text(json.dumps(plan).replace('"degree": 3', f'"degree": {"9" * 400}', 1))
    line = refused_here(capsys, ["validate", str(path)], "degree", "401 digits")
    assert len(line) < 300   # the number is not echoed


@pytest.mark.parametrize("name, text", [
    ("deep.yaml", "a: " + "[" * 100_000 + "]" * 100_000 + "\n"),
    ("deep.json", "[" * 100_000 + "]" * 100_000),
    ("deep.toml", "a = " + "[" * 100_000 + "]" * 100_000 + "\n"),
    ("shallow.json", json.dumps({"robots": json.loads("[" * 40 + "]" * 40)})),
])
def test_deeply_nested_documents_are_refused(capsys, tmp_path, name, text):
    path = scenario(tmp_path, name, text)
    argv = (["import", "dbcbs", path, "-o", str(tmp_path / "o.toml")] if name.endswith("yaml")
            else ["run", path, *RUN])
    refused_here(capsys, argv, name, "nested")


def test_a_deeply_nested_plan_is_refused(capsys, tmp_path):
    path = scenario(tmp_path, "deep_plan.json",
                    '{"format": "mapp-plan/1", "robots": ' + "[" * 100_000 + "]" * 100_000 + "}")
    refused_here(capsys, ["validate", path], "deep_plan.json", "nested")


def test_a_pgm_pixel_beyond_its_maxval_is_refused(capsys, tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P2\n2 2\n255\n1 2 3 " + b"9" * 40 + b"\n")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "team.toml").write_text('[[robots]]\nid = "a"\nstart = [0.02, 0.02, 0]\n'
                                        'goal = [0.08, 0.08, 0]\n')
    refused_here(capsys, ["import", "rosmap", str(tmp_path / "m.yaml"), "--robots",
                          str(tmp_path / "team.toml"), "-o", str(tmp_path / "o.toml")],
                 "m.pgm", "<raster>", "exceeds maxval 255")


# --- silently accepted nonsense -------------------------------------------------------------


@pytest.mark.parametrize("heading, words", [
    ("180", ("robots[0].start", "outside [-2 pi, 2 pi]", "radians", "3.14159 rad")),
    ("1e17", ("robots[0].start", "outside [-2 pi, 2 pi]", "radians")),
])
def test_headings_outside_two_pi_are_refused_as_not_radians(capsys, tmp_path, heading, words):
    path = scenario(tmp_path, "deg.toml", BASE.replace(START, f"start = [-1.3, -0.7, {heading}]"))
    refused_here(capsys, ["run", path, *RUN], *words)


def test_headings_within_two_pi_are_kept(tmp_path):
    from common.world.scenario import load_scenario
    path = scenario(tmp_path, "turn.toml", BASE.replace(START, "start = [-1.3, -0.7, -6.2]"))
    assert load_scenario(path).robots[0].start[2] == -6.2


@pytest.mark.parametrize("edit, words", [
    (("xmax = 1.6", "xmax = 1e308"), ("workspace.xmax", "the limit is 10,000 m")),
    (("v_max = 0.1", "v_max = 300"), ("v_max", "the limit is 100 m/s")),
    (("safety_radius = 0.1075", "safety_radius = 5"), ("safety_radius", "does not fit")),
])
def test_magnitudes_no_robot_has_are_refused(capsys, tmp_path, edit, words):
    path = scenario(tmp_path, "big.toml", BASE.replace(*edit))
    refused_here(capsys, ["run", path, *RUN], *words)


@pytest.mark.parametrize("field, value, words", [
    ("length", -5.0, ("robots[0].length", ">= 0")),
    ("travel_time", "29.5", ("robots[0].travel_time", "must be a number")),
    ("degree", 40, ("robots[0].degree", "the limit is 10")),
    ("speed", 1e9, ("robots[0].speed", "m/s")),
    ("departure", -1.0, ("robots[0].departure", ">= 0")),
    # a bare number where a list belongs (the fuzzer found len() of a 0-d array, exit 5)
    ("weights", 0, ("robots[0]", "inconsistent")),
    ("knots", 0.5, ("robots[0]", "inconsistent")),
    ("control_points", 1, ("robots[0]", "inconsistent")),
])
def test_plan_fields_are_checked_for_range_and_type(capsys, tmp_path, plan, field, value, words):
    plan = json.loads(json.dumps(plan))
    plan["robots"][0][field] = value
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(plan))
    refused_here(capsys, ["validate", str(path)], "edited.json", *words)


def _edited(plan: dict, tmp_path, edit) -> str:
    plan = plan_with_motions(plan)
    edit(plan["robots"][0])
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(plan))
    return str(path)


def _motion(index, name, value):
    def edit(entry):
        entry["motions"][index][name] = value
    return edit


@pytest.mark.parametrize("edit, words", [
    (_motion(0, "angle", "1.5"), ("robots[0].motions[0].angle", "must be a number")),
    (_motion(0, "start", -1.0), ("robots[0].motions[0].start", ">= 0")),
    (_motion(2, "duration", None), ("robots[0].motions[2].duration", "must be a number")),
    (_motion(1, "direction", "backwards"), ("robots[0].motions[1].direction", "unknown")),
    (_motion(1, "speed", 1e9), ("robots[0].motions[1].speed", "m/s")),
    (_motion(1, "kind", "teleport"), ("robots[0].motions[1].kind", "turn")),
    (lambda e: e["motions"].extend([e["motions"][1]] * 100_000), ("motions[3]", "second drive")),
    (lambda e: e.update(motions={"kind": "drive"}), ("robots[0].motions", "a list")),
    (lambda e: e.update(model=["diff-drive"]), ("robots[0].model", "unknown motion model")),
    (lambda e: e.pop("model"), ("robots[0].motions", "only a diff-drive entry")),
])
def test_plan_motions_are_checked_for_shape_type_and_range(capsys, tmp_path, plan, edit, words):
    refused_here(capsys, ["validate", _edited(plan, tmp_path, edit)], "edited.json", *words)


@pytest.mark.parametrize("edit, code", [
    (_motion(0, "start", 1e308), 1), (_motion(0, "duration", 1e308), 1),
    (_motion(0, "angle", 1e308), 1), (_motion(2, "angle", -1e308), 1),
    (_motion(1, "start", 1e308), 1),
    (_motion(2, "duration", 1e308), 0),   # a long turn of 0 at the goal: nothing wrong
])
def test_huge_motion_times_and_angles_get_a_verdict(capsys, tmp_path, plan, edit, code):
    assert main(["validate", _edited(plan, tmp_path, lambda e: None)]) == 0
    capsys.readouterr()
    assert main(["validate", _edited(plan, tmp_path, edit)]) == code
    out = capsys.readouterr().out
    assert ("violation [" in out) == bool(code)
    assert out.splitlines()[-1] == ("NOT feasible" if code else "feasible")


@pytest.mark.parametrize("flag", ["--agent-wait", "--disturbance", "--time-scale"])
@pytest.mark.parametrize("value", ["nan", "inf"])
def test_non_finite_flags_are_refused_by_name(capsys, flag, value):
    refused_here(capsys, ["run", "scenario1-2", *RUN, flag, value], flag, "invalid finite value")


def test_a_zero_agent_wait_is_refused(capsys):
    refused_here(capsys, ["run", "scenario1-2", *RUN, "--agent-wait", "0"], "--agent-wait", "> 0")


# --- wrong reason or code -------------------------------------------------------------------


def test_yaml_1_1_number_forms_are_read_as_nav2_reads_them(capsys, tmp_path):
    pixels = np.full((20, 40), 254, dtype=np.uint8)
    pixels[8:12, 18:22] = 0
    write_pgm(tmp_path / "m.pgm", pixels)
    (tmp_path / "team.toml").write_text('[[robots]]\nid = "a"\nstart = [-0.6, -0.2, 0]\n'
                                        'goal = [0.6, 0.2, 0]\nradius = 0.05\n'
                                        'safety_radius = 0.1\n')
    yaml_text = ("image: m.pgm\nresolution: {res}\norigin: [-1.0, -0.5, 0]\n"
                 "occupied_thresh: 0.65\nfree_thresh: 1.96e-1\n")
    (tmp_path / "m.yaml").write_text(yaml_text.format(res="5e-2"))   # YAML 1.1: strings
    out = tmp_path / "m.toml"
    assert main(["import", "rosmap", str(tmp_path / "m.yaml"), "--robots",
                 str(tmp_path / "team.toml"), "-o", str(out)]) == 0, capsys.readouterr().err
    assert "xmax = 1.0" in out.read_text()
    (tmp_path / "m.yaml").write_text(yaml_text.format(res="1e-300"))
    refused_here(capsys, ["import", "rosmap", str(tmp_path / "m.yaml"), "--robots",
                          str(tmp_path / "team.toml"), "-o", str(out)],
                 "resolution", "at least 1e-06 m", "1e-300")


def test_an_unwritable_import_output_exits_2(capsys, tmp_path):
    path = scenario(tmp_path, "ok.yaml", "environment:\n  min: [0, 0]\n  max: [5, 5]\n"
                    "robots:\n  - type: unicycle_first_order_0\n    start: [1, 1, 0]\n"
                    "    goal: [4, 4, 0]\n")
    blocker = tmp_path / "file"
    blocker.write_text("")
    refused_here(capsys, ["import", "dbcbs", path, "-o", str(blocker / "out.toml")],
                 "cannot write", "out.toml")


# --- exit 1 means two things ----------------------------------------------------------------


def test_validate_gives_an_internal_error_a_code_of_its_own(capsys, tmp_path, plan, monkeypatch):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    assert main(["validate", str(path)]) in (0, 1)   # a verdict
    capsys.readouterr()

    def broken(*args):
        raise ZeroDivisionError("a bug")
    monkeypatch.setattr("common.plans.validate._validate", broken)
    assert main(["validate", str(path)]) == EXIT_VALIDATE_INTERNAL == 5
    err = capsys.readouterr().err
    assert "internal error" in err and "ZeroDivisionError" in err and "Traceback" not in err


# --- found by the fuzzer (tests/test_fuzz_faces.py) -----------------------------------------


@pytest.mark.parametrize("team, field", [
    ('robot_defaults = -1\n[[robots]]\nid = "a"\nstart = [1, 1, 0]\ngoal = [2, 2, 0]\n',
     "robot_defaults"),
    ('[[robots]]\nid = "a"\nstart = [1, 1, 0]\ngoal = [2, 2, 0]\nwhen = 1979-05-27\n',
     "robots[0].when"),
])
def test_junk_in_a_maps_robots_file_is_refused_by_field(capsys, tmp_path, team, field):
    pixels = np.full((60, 60), 254, dtype=np.uint8)
    pixels[0, :] = pixels[-1, :] = pixels[:, 0] = pixels[:, -1] = 0
    write_pgm(tmp_path / "m.pgm", pixels)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "team.toml").write_text(team)
    refused_here(capsys, ["import", "rosmap", str(tmp_path / "m.yaml"), "--robots",
                          str(tmp_path / "team.toml"), "-o", str(tmp_path / "o.toml")],
                 "team.toml", field)


def test_a_map_image_of_400_digit_size_is_refused(capsys, tmp_path):
    """A PGM header whose width has 400 digits: the cell count is beyond any float, and the
    refusal still says how large (a fuzzer case that once ended in an OverflowError)."""
    (tmp_path / "huge.pgm").write_bytes(b"P5\n" + b"9" * 400 + b" 2\n255\n" + bytes(8))
    (tmp_path / "huge.yaml").write_text("image: huge.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "team.toml").write_text('[[robots]]\nid = "a"\nstart = [1, 1, 0]\n'
                                        'goal = [2, 2, 0]\n')
    refused_here(capsys, ["import", "rosmap", str(tmp_path / "huge.yaml"), "--robots",
                          str(tmp_path / "team.toml"), "-o", str(tmp_path / "h.toml")],
                 "huge.pgm", "2e400", "the limit is")


def test_a_map_of_huge_cells_against_a_small_rho_checks_on_a_bounded_lattice():
    # found by the fuzzer: 30 m cells and rho 0.1075 m asked the turning-room check for a
    # clearance lattice of 100 million points (762 MiB in one array, an out-of-memory crash)
    from common.world import feasibility
    rows = ["." * 32] * 8 + ["." * 14 + "####" + "." * 14] * 4 + ["." * 32] * 8
    scenario = scenario_from_dict({
        "workspace": {"xmin": -480, "ymin": -300, "xmax": 480, "ymax": 300},
        "obstacles": [{"grid": {"origin": [-480, -300], "resolution": 30, "rows": rows}}],
        "robots": [{"id": "a", "start": [-300, -150, 0], "goal": [300, 150, 0]},
                   {"id": "b", "start": [-300, 150, 0], "goal": [300, -150, 0]}]})
    space = feasibility._GridFreeSpace(scenario, 0.1075)
    assert space.labels.size <= 1.01 * feasibility._LATTICE_MAX
    feasibility.check_plannable(scenario)   # a necessary-condition test: it may only lean to room
