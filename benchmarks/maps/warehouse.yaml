# 30 x 50 m, 0.03 m cells: shelves, aisles, offices, doors; drawn by benchmarks/map_drawing.py (not a map of nav2's)
image: warehouse.png
mode: trinary
resolution: 0.03
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
