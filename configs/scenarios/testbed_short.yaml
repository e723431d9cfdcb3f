# The namespace testbed's short mission: base, 2 support robots and the
# agent in a straight 60 m corridor; the agent walks out to 56 m from the base.
# Faster than the paper (0.3 m/s instead of 0.2 m/s, as fast as a Khepera III's
# motors go: 0.333 m/s open loop) so that the real-time run takes about three minutes; radio range 28 m, so the full chain (base, r1, r2,
# agent) is needed only for the last few metres and there is room for a chain to
# re-form after faults on a relay. Units: m, s, rad, m/s.
name: testbed_short
map: ../maps/testbed_straight60.yaml
seed: 1
duration_s: 280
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
