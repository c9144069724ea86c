"""The world a plan is made for: robots, workspace and obstacles (`model`), scenario files and
the built-in scenarios (`scenario`, `document`, `scenarios/`), the clearance to walls and
obstacles (`obstacle_field`), and inputs no plan can solve (`feasibility`)."""
