# The agent alone with the base (no support robots): it loses the base near r_max.
# Used by the tests to show that the relays are what make the reach. Units: m, s.
name: agent_alone
map: ../maps/corridor.yaml
seed: 1
duration_s: 400        # out to where the base is lost (~120 s), then home (~130 s)
speed_mps: 0.2
base:
  position: [1.3, -1.5]
agent:
  start: [2.5, -1.5, 0.0]
  waypoints:
    - [40.0, -1.5]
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
