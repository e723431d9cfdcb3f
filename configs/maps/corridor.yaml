# Corridor after the seed paper's experiment: a 4 m wide corridor running 51 m
# along +x from the base, then turning 30 degrees left for 55 m. Past the turn
# the corridor's inner wall hides the base (no line of sight).
# Walls: [x1, y1, x2, y2] in m.
name: corridor
walls:
  - [-1, -3.5, -1, 0.5]
  - [-1, 0.5, 49.464, 0.5]
  - [-1, -3.5, 50.536, -3.5]
  - [49.464, 0.5, 96.631, 27.732]
  - [50.536, -3.5, 98.631, 24.268]
  - [96.631, 27.732, 98.631, 24.268]
