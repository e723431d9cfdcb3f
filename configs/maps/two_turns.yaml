# Two right-angle turns: 4 m wide corridors, 36 m along +x from the base, 20 m along
# +y, 36 m along +x again. Round each turn the corridor's walls hide what lies
# behind: a link across a turn crosses one or two walls, so relays must stand where
# they see both legs (at the corners). 5 hops of ~18.5 m cover the 92 m of
# corridor: base, a relay halfway along each long leg, one at each corner, agent.
# Walls: [x1, y1, x2, y2] in m.
name: two_turns
walls:
  - [-1.0, -3.5, -1.0, 0.5]       # start cap
  - [-1.0, -3.5, 39.3, -3.5]      # leg 1, right side (outer wall of turn 1)
  - [-1.0, 0.5, 35.3, 0.5]        # leg 1, left side (inner corner of turn 1 at its end)
  - [39.3, -3.5, 39.3, 16.5]      # leg 2, right side (inner corner of turn 2 at its end)
  - [35.3, 0.5, 35.3, 20.5]       # leg 2, left side (outer wall of turn 2)
  - [35.3, 20.5, 75.3, 20.5]      # leg 3, left side
  - [39.3, 16.5, 75.3, 16.5]      # leg 3, right side
  - [75.3, 16.5, 75.3, 20.5]      # end cap
