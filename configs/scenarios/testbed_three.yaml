# The namespace testbed's three-node line: base, one robot, the agent, all
# within radio range of each other; the test cuts the direct base-agent link and
# waits for the route to go via the robot. The agent has one waypoint next to its
# start, so it stays put. Units: m, s, rad, m/s.
name: testbed_three
map: ../maps/testbed_straight60.yaml
seed: 1
duration_s: 60
tick_s: 0.1
speed_mps: 0.2
base:
  id: base
  position: [1.3, -1.5]
robots:
  - {id: robot, start: [10.0, -1.5, 0.0]}
agent:
  id: agent
  start: [19.0, -1.5, 0.0]
  waypoints:
    - [19.5, -1.5]
  finish_at: goal       # a testbed run ends at the last waypoint
radio:
  model: disk
  r_max_m: 25.0
  mac_retries: 3
routing:
  daemon: olsrd            # olsrd | babeld: the daemon it stands for, the testbed runs it
  hello_interval_s: 0.2
  hello_jitter_s: 0.02
  hellos_to_detect: 2
  neighbour_hold_s: 0.6
  tc_interval_s: 0.4
  topology_hold_s: 1.2
warmup_s: 5.0
laser:
  period_s: 0.1
  noise_m: 0.005
