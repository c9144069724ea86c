# 30 x 15 m, 0.05 m cells: a hall with crates and a workshop; drawn by benchmarks/map_drawing.py (not a map of nav2's)
image: depot.png
mode: trinary
resolution: 0.05
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
