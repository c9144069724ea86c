"""Scenarios from other tools' formats: db-CBS instances and ROS (nav2 map_server) maps.

Each importer returns a scenario document (the dict `common.world.scenario.scenario_from_dict`
validates) and the assumptions it made, which `toml_text` writes as comments above it.
Errors are `ImportFormatError` with the file, the field and the reason, like `ScenarioError`.
"""
from __future__ import annotations


class ImportFormatError(ValueError):
    """An input another tool wrote that cannot be turned into a scenario as it is."""

    def __init__(self, file: str, field: str, reason: str):
        super().__init__(file, field, reason)
        self.file = file
        self.field = field
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.file}: {self.field}: {self.reason}"
