"""The planner's last resort: the solvability certificate (`certificate`), the plan that
follows its witness one robot at a time (`sequential_plan`), the witness's arcs and tangents as
exact NURBS (`arc_path`), and earlier departures (`departure_compaction`)."""
