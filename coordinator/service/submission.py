"""What the service checks of a submission before it queues it, and the first lines of a job:
the same checks, refusals and notes as `mapp run` (the client has made them already; a
submission from elsewhere is checked again)."""
from __future__ import annotations

from common.world.feasibility import Unplannable, check_plannable
from common.world.model import Scenario
from common.world.scenario import ScenarioError, scenario_from_dict

from .job import PROG
from .options import job_options, track_settings_of

SOURCE = "<submitted scenario>"


def accept(scenario_doc: dict, options: dict):
    """(the scenario, the options as stored, header(job, service) -> its first lines);
    ScenarioError (a ValueError) for what `mapp run` would refuse."""
    scenario = scenario_from_dict(scenario_doc, file=SOURCE)
    try:
        check_plannable(scenario)
    except Unplannable as exc:
        raise ScenarioError(SOURCE, exc.field, exc.reason) from None
    track = track_settings_of(options)
    stored = job_options(track, figures=bool(options.get("figures", True)))
    return scenario, stored, lambda job, service: header_lines(scenario, job, service)


def header_lines(scenario: Scenario, job: str, service: str) -> list[str]:
    """What `mapp run` says before it plans, for a job."""
    from common.planner.preflight import notes
    from coordinator.progress import budget
    cfg = scenario.planner
    lines = [f"{PROG} {scenario.name}: {len(scenario.robots)} robots, seed {cfg.seed}, schedule "
             f"{cfg.schedule}, {budget(cfg)}, job {job} of service {service}"]
    lines += [f"{PROG}: note: {line}" for line in notes(scenario)]
    return lines
