# Bench scenario: 50 support robots start packed near the base of the corridor,
# the agent walks out: the simulator's cost with a large team. Units: m, s, rad.
name: swarm50
map: ../maps/corridor.yaml
seed: 1
duration_s: 300
speed_mps: 0.2
base:
  position: [1.3, -1.5]
robots:
  - {id: r1, start: [2.2, -3.00, 0.0]}
  - {id: r2, start: [2.2, -2.25, 0.0]}
  - {id: r3, start: [2.2, -1.50, 0.0]}
  - {id: r4, start: [2.2, -0.75, 0.0]}
  - {id: r5, start: [2.2, 0.00, 0.0]}
  - {id: r6, start: [3.0, -3.00, 0.0]}
  - {id: r7, start: [3.0, -2.25, 0.0]}
  - {id: r8, start: [3.0, -1.50, 0.0]}
  - {id: r9, start: [3.0, -0.75, 0.0]}
  - {id: r10, start: [3.0, 0.00, 0.0]}
  - {id: r11, start: [3.8, -3.00, 0.0]}
  - {id: r12, start: [3.8, -2.25, 0.0]}
  - {id: r13, start: [3.8, -1.50, 0.0]}
  - {id: r14, start: [3.8, -0.75, 0.0]}
  - {id: r15, start: [3.8, 0.00, 0.0]}
  - {id: r16, start: [4.6, -3.00, 0.0]}
  - {id: r17, start: [4.6, -2.25, 0.0]}
  - {id: r18, start: [4.6, -1.50, 0.0]}
  - {id: r19, start: [4.6, -0.75, 0.0]}
  - {id: r20, start: [4.6, 0.00, 0.0]}
  - {id: r21, start: [5.4, -3.00, 0.0]}
  - {id: r22, start: [5.4, -2.25, 0.0]}
  - {id: r23, start: [5.4, -1.50, 0.0]}
  - {id: r24, start: [5.4, -0.75, 0.0]}
  - {id: r25, start: [5.4, 0.00, 0.0]}
  - {id: r26, start: [6.2, -3.00, 0.0]}
  - {id: r27, start: [6.2, -2.25, 0.0]}
  - {id: r28, start: [6.2, -1.50, 0.0]}
  - {id: r29, start: [6.2, -0.75, 0.0]}
  - {id: r30, start: [6.2, 0.00, 0.0]}
  - {id: r31, start: [7.0, -3.00, 0.0]}
  - {id: r32, start: [7.0, -2.25, 0.0]}
  - {id: r33, start: [7.0, -1.50, 0.0]}
  - {id: r34, start: [7.0, -0.75, 0.0]}
  - {id: r35, start: [7.0, 0.00, 0.0]}
  - {id: r36, start: [7.8, -3.00, 0.0]}
  - {id: r37, start: [7.8, -2.25, 0.0]}
  - {id: r38, start: [7.8, -1.50, 0.0]}
  - {id: r39, start: [7.8, -0.75, 0.0]}
  - {id: r40, start: [7.8, 0.00, 0.0]}
  - {id: r41, start: [8.6, -3.00, 0.0]}
  - {id: r42, start: [8.6, -2.25, 0.0]}
  - {id: r43, start: [8.6, -1.50, 0.0]}
  - {id: r44, start: [8.6, -0.75, 0.0]}
  - {id: r45, start: [8.6, 0.00, 0.0]}
  - {id: r46, start: [9.4, -3.00, 0.0]}
  - {id: r47, start: [9.4, -2.25, 0.0]}
  - {id: r48, start: [9.4, -1.50, 0.0]}
  - {id: r49, start: [9.4, -0.75, 0.0]}
  - {id: r50, start: [9.4, 0.00, 0.0]}
agent:
  start: [11.0, -1.5, 0.0]
  waypoints:
    - [49.0, -1.5]
    - [73.4, 12.0]
radio:
  model: disk
  r_max_m: 25.0
routing:                 # the model's timers before they followed configs/olsrd.conf
  daemon: olsrd            # olsrd | babeld: the daemon it stands for, the testbed runs it
  hello_interval_s: 1.0
  hello_jitter_s: 0.1
  hellos_to_detect: 2
  neighbour_hold_s: 3.0
  tc_interval_s: 2.0
  topology_hold_s: 6.0
