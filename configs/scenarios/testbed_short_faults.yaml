# The testbed's short mission (testbed_short.yaml) with the faults of its fault test
# (tests/testbed/test_mission.py), in the simulator: a relay's routing daemon
# restarts, a relay's manetd is killed and restarted (its Brain starts from nothing),
# and the whole mesh loses 20 % of its frames for 15 s. The agent must still reach
# its last waypoint and come back. Units: m, s.
name: testbed_short_faults
map: ../maps/testbed_straight60.yaml
seed: 1
duration_s: 480
tick_s: 0.1
speed_mps: 0.3
base:
  id: base
  position: [1.3, -1.5]
robots:
  - {id: r1, start: [2.4, -0.6, 0.0]}
  - {id: r2, start: [2.4, -2.4, 0.0]}
agent:
  id: agent
  start: [3.6, -1.5, 0.0]
  waypoints:
    - [30.0, -1.5]
    - [57.5, -1.5]       # 56.2 m from the base
  finish_at: goal       # a testbed run ends at the last waypoint
radio:
  model: disk
  r_max_m: 28.0
  mac_retries: 3
routing:                 # babeld in the testbed: hello_interval_s is its hello interval
  daemon: babeld            # olsrd | babeld: the daemon it stands for, the testbed runs it
  hello_interval_s: 0.2
  hello_jitter_s: 0.02
  hellos_to_detect: 2
  neighbour_hold_s: 0.6
  tc_interval_s: 0.4
  topology_hold_s: 1.2
warmup_s: 8.0
traffic:
  telemetry_rate_hz: 10.0
  hop_limit: 16
laser:
  period_s: 0.1
  noise_m: 0.005
body:
  diameter_m: 0.12
  drive:
    wheel_max_radps: 16.2  # 0.332 m/s rim speed: the motors' open-loop top speed
faults:                  # a process fault without a node hits a robot on the path then
  - {at_s: 92.0, action: restart_routing}   # ~5 s after a relay became needed
  - {at_s: 108.0, action: kill_manetd, restart_after_s: 1.0}
  - {at_s: 120.0, action: mesh_loss, loss: 0.2}
  - {at_s: 145.0, action: mesh_loss_clear}
