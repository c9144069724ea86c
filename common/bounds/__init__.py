"""Lower bounds on what any plan can achieve under the paper's model: shortest Dubins paths
(`dubins`), shortest free paths around obstacles (`free_path`), and each robot's earliest
arrival and a plan's distance from it (`arrival`)."""
