"""Executing a plan: robust vector-field path tracking (paper section III-C) and its simulation.

Pure computation, no I/O, no networking. One concept per module:

| module | what |
|---|---|
| `defaults` | the default gains, steps and tolerances |
| `margins` | the tube radius r_control and what a safety radius allows |
| `path` | `SampledPath`: arc lengths, tangents, nearest point |
| `field` | the robust vector field |
| `robot` | `RobotModel` (the interface `mapp-tracker --model` plugs into) and `Unicycle` |
| `disturbances` | bounded velocity disturbances (random, worst case) |
| `tracker` | `PathTracker`: one robot following one path |
| `clock` | the shared execution clock and the progress checks |
| `execution` | `Execution`, a recorded execution and its metrics; `ExecutionStop` |
| `simulation` | `simulate`: trackers in lockstep |
| `from_plan` | a plan's tracking options, margins and trackers |
| `records` | one robot's record on the wire, and the merge of the records |
"""
from common.tracking.robot import RobotModel, Unicycle

__all__ = ["RobotModel", "Unicycle"]   # the interface `mapp-tracker --model` plugs into
