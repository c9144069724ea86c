"""The planner (Algorithm 1 of the paper, and what this project adds to it).

One robot's subproblem: `problem` (cost and constraints of a population, via the compiled
`kernels`), `constraints` (each constraint, its weight, the one sum), `scenario_geometry` (what
all subproblems of a scenario share), `trajectory` (timed paths). Its optimiser: `lshade`
(LSHADE-COP, ask/tell) with a `ranking` strategy. Initialisation: `pose_ends` (orientation
points), `route_seed` and `route_fit` (curves through the free space), `seed_plan` (epoch 0's
joint plan), `explicit_memory` (every run's population). Co-evolution: `messages`, `agent`
(one robot's subpopulation), `coevolution` (the coordinator's rule and the driver), `solution`
(complete solutions, incrementally).
"""
