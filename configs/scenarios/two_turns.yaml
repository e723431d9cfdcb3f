# Line of sight matters more than in the paper's corridor: two right-angle turns
# (configs/maps/two_turns.yaml), the radio and routing of corridor_realistic.yaml.
# The agent walks the 92 m of corridor to its end (74 m from the base) and back;
# four support robots can cover it with one relay at each corner and one halfway
# along each long leg (5 hops of ~18.5 m, where a free-space link delivers ~92 %).
# Units: m, s, rad, m/s, dB.
name: two_turns
map: ../maps/two_turns.yaml
seed: 1
# 0.2 m/s over ~89 m out and ~89 m back takes ~890 s of driving alone, plus the
# agent's halts while the chain stretches: the mission runs 1500 s.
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
    - [20.0, -1.5]
    - [37.3, -1.5]       # turn 1
    - [37.3, 18.5]       # turn 2
    - [73.3, 18.5]       # the far end, 74.4 m from the base
  # the Brain then comes back to the start by the same waypoints
radio:
  model: shadowing
  # Calibration (free space, no shadowing): 90 % of broadcast frames at 19.0 m,
  # 50 % at 25.1 m, 5 % (min_quality: no link) at r_max_m = 33 m: the paper's
  # 20-25 m direct range is where links are good to fair.
  r_max_m: 33.0
  path_loss_exponent: 3.0  # ns-3 LogDistancePropagationLossModel's default
  wall_loss_db: 6.0        # per wall crossed, as corridor_walls
  sigma_db: 3.0            # 3GPP TR 38.901 indoor office, line of sight: 3 dB ...
  d_corr_m: 10.0           # ... decorrelated over 10 m
  fading_m: 3.3            # Nakagami-m of 38.901's line-of-sight Rician K of 7 dB
  mac_retries: 3
routing:                   # olsrd as the robots run it: LinkQualityLevel 2 (etx_ff)
  daemon: olsrd            # olsrd | babeld: the daemon it stands for, the testbed runs it
  daemon_config: ../olsrd.conf  # its timers, metric and fisheye (HelloInterval 1 s, ...)
brain:
  r_max_m: 25.0            # the distance prior: the paper's range, 50 % delivery here
  agent_outbound_limit_s: 900.0  # the way back (~75 m at 0.2 m/s, with halts) fits the 1500 s
warmup_s: 10.0
traffic:
  telemetry_rate_hz: 10.0
  hop_limit: 16
laser:
  period_s: 0.1
  noise_m: 0.005
body:
  diameter_m: 0.12
