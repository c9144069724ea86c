"""Plans: the mapp-plan/1 file (`plan`), the dense check every verdict uses, independent of the
planner on purpose (`validate`), and checkpoints of a run (`checkpoint`)."""
