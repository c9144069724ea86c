# 40 x 40 m, 0.05 m cells: containers, an unmapped corner; drawn by benchmarks/map_drawing.py (not a map of nav2's)
image: yard.png
mode: trinary
resolution: 0.05
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
