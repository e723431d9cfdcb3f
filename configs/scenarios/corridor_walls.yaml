# The seed paper's corridor mission (Mehta, Arrichiello): the agent walks ~100 m
# (Euclidean) away from the base, round a turn that hides the base, and back; four
# support robots keep it connected. Units: m, s, rad, m/s.
name: corridor_walls
map: ../maps/corridor.yaml
seed: 1
# 0.2 m/s over ~101 m out and ~101 m back takes ~1010 s of driving alone (700 s only
# covers the way out and part of the way back), plus the agent's halts while the chain
# stretches: the mission runs 1500 s.
duration_s: 1500
tick_s: 0.1
speed_mps: 0.2
base:
  id: base
  position: [1.3, -1.5]
robots:
  - {id: r1, start: [2.4, -0.6, 0.0]}
  - {id: r2, start: [2.4, -2.4, 0.0]}
  - {id: r3, start: [3.6, -0.6, 0.0]}
  - {id: r4, start: [3.6, -2.4, 0.0]}
agent:
  id: agent
  start: [4.8, -1.5, 0.0]
  waypoints:
    - [25.0, -1.5]
    - [49.0, -1.5]
    - [73.4, 12.0]
    - [96.8, 25.5]       # 99.2 m from the base, past the turn
  # the Brain then comes back to the start by the same waypoints
radio:
  model: log_distance   # path loss with 6 dB per wall crossed: corners matter
  path_loss_exponent: 3.0
  wall_loss_db: 6.0
  fade_db: 0.3
  r_max_m: 25.0
  mac_retries: 3
routing:                 # olsrd-like link-state daemon
  daemon: olsrd            # olsrd | babeld: the daemon it stands for, the testbed runs it
  hello_interval_s: 1.0
  hello_jitter_s: 0.1
  hellos_to_detect: 2
  neighbour_hold_s: 3.0
  tc_interval_s: 2.0
  topology_hold_s: 6.0
brain:
  agent_outbound_limit_s: 850.0  # the way back (~100 m at 0.2 m/s, with halts) fits the 1500 s
warmup_s: 10.0
traffic:
  telemetry_rate_hz: 10.0
  hop_limit: 16
laser:
  period_s: 0.1
  noise_m: 0.005
body:
  diameter_m: 0.12
