"""Where a run starts: how each path leaves its start and reaches its goal (`pose_ends`), route
seeds through the free space (`route_seed`) and the curves fitted to them (`route_fit`), epoch
0's joint plan (`seed_plan`), and every agent run's population around the accepted best
(`explicit_memory`)."""
