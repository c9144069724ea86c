"""A job's options as they travel and are stored: what `mapp run`'s flags say besides the
scenario (the planner's flags are applied to the scenario itself), checked at both ends."""
from __future__ import annotations

import math

from common.world.scenario import ScenarioError

from coordinator.pipeline import TrackSettings


def job_options(track: TrackSettings | None, *, figures: bool) -> dict:
    """The options of a submission (`track`: None with --no-track)."""
    return {"figures": figures,
            "track": None if track is None else {
                "disturbance": track.disturbance, "mode": track.mode,
                "schedule_keeping": track.schedule_keeping, "gif": track.gif,
                "time_scale": track.time_scale}}


def track_settings_of(options: dict) -> TrackSettings | None:
    """The tracking settings of stored or received options; ScenarioError naming the field."""
    from common.tracking.disturbances import MODES
    if not isinstance(options, dict) or not isinstance(options.get("figures", True), bool):
        raise ScenarioError("<submission>", "options", "not a map with a boolean `figures`")
    track = options.get("track")
    if track is None:
        return None
    if not isinstance(track, dict):
        raise ScenarioError("<submission>", "options.track", "not a map")
    du, mode, scale = track.get("disturbance"), track.get("mode"), track.get("time_scale", 0.0)
    if du is not None and not (isinstance(du, (int, float)) and math.isfinite(du) and du >= 0):
        raise ScenarioError("<submission>", "--disturbance", "must be >= 0")
    if mode not in MODES:
        raise ScenarioError("<submission>", "--disturbance-mode", f"must be one of {sorted(MODES)}")
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale >= 0):
        raise ScenarioError("<submission>", "--time-scale", "must be >= 0")
    return TrackSettings(du, mode, bool(track.get("schedule_keeping")), bool(track.get("gif")),
                         float(scale))
