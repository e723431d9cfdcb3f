# The seed paper's corridor mission (Mehta, Arrichiello) under a realistic radio:
# log-distance path loss with 6 dB per wall, log-normal shadowing correlated in space
# and per-frame fading (manetd/sim/radio.py, ShadowingRadio), routed by olsrd's ETX
# with the timers of configs/olsrd.conf. Same team and waypoints as corridor.yaml.
# Units: m, s, rad, m/s, dB.
name: corridor_realistic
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
  agent_outbound_limit_s: 900.0  # the way back (~100 m at 0.2 m/s, with halts) fits the 1500 s
warmup_s: 10.0
traffic:
  telemetry_rate_hz: 10.0
  hop_limit: 16
laser:
  period_s: 0.1
  noise_m: 0.005
body:
  diameter_m: 0.12
