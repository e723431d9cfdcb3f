# A straight corridor for the namespace testbed's short mission: 4 m wide, 63 m
# long along +x, closed at both ends. Walls: [x1, y1, x2, y2] in m.
name: testbed_straight60
walls:
  - [-1, -3.5, -1, 0.5]
  - [-1, 0.5, 62, 0.5]
  - [-1, -3.5, 62, -3.5]
  - [62, -3.5, 62, 0.5]
