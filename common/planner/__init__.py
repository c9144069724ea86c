"""The planner (Algorithm 1 of the paper, and what this project adds to it).

One robot's subproblem: `problem` (cost and constraints of a population, via the compiled
`kernels` and `temporal_kernels`), `constraints` (each constraint as data: its measure, its
weight; the one sum), `scenario_geometry` (what all subproblems of a scenario share),
`trajectory` (timed paths). Its search: `search/` (LSHADE-COP, ask/tell, with a ranking
strategy). Where a run starts: `seeding/` (orientation points, route seeds, epoch 0's joint
plan, every run's population). Co-evolution: `messages`, `agent` (one robot's subpopulation),
`coevolution` (the coordinator's rule and the driver), `solution` (complete solutions,
incrementally). The last resort: `fallback/` (the solvability certificate and the plan that
follows its witness). `warmup` compiles every kernel ahead of use.
"""
