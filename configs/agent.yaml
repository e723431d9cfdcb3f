# manetd: the agent (a Khepera III following its own waypoints; olsrd mesh).
# The telemetry sender (systemd/manet-telemetry.service) runs beside it.

node:
  id: agent
  kind: agent

team:
  base: base
  agent: agent
  roster:
    base: 10.42.0.1
    agent: 10.42.0.2
    r1: 10.42.0.11
    r2: 10.42.0.12
    r3: 10.42.0.13
    r4: 10.42.0.14

mesh:
  interface: wlan0
  routing:
    source: netlink
    daemon: olsrd
    table: 254
    protocol: 100

beacons:
  port: 7070
  delivery: broadcast          # or unicast
  key_file: /etc/manetd/team.key   # make it once per team: manetd keygen /etc/manetd/team.key

telemetry:
  # The key manet-telemetry signs the agent's telemetry with (the base's
  # manet-lossd verifies it): the agent and the base hold it, no robot.
  # Make it once: manetd keygen /etc/manetd/telemetry.key
  key_file: /etc/manetd/telemetry.key

control:
  rate_hz: 20.0
  laser_stale_s: 0.5
  blind: stop

drive:
  wheel_radius_m: 0.0205
  axle_m: 0.0885
  lookahead_m: 0.05

hardware:
  laser:
    backend: urg
    url: /dev/urg
    rate_hz: 10.0
  base:
    backend: khepera3
    url: /dev/ttyS1
    khepera: {wheel_diameter_m: 0.041, axle_m: 0.0885}

status:
  socket: /run/manetd/status.sock

recording:                     # own state every tick, MCAP (manetd report); README "Recording"
  enabled: true
  dir: /var/lib/manetd/recordings  # the unit's StateDirectory
  max_total_bytes: 2147483648  # the oldest files go first; 64 MiB or 10 min per file
  min_free_bytes: 268435456    # below: recording stops (logged), control goes on

view: {enabled: true, port: 7072, period_s: 0.5}   # this node's state to the base's team view

# map: /etc/manetd/corridor.yaml   # the known map: walls for the Brain's link prior

initial_pose: {x_m: 1.0, y_m: 0.0, theta_rad: 0.0}

waypoints:                     # m, world frame; followed out and back
  - [5.0, 0.0]
  - [10.0, 0.0]
  - [15.0, 1.5]
  - [20.0, 1.5]

brain:
  v_max_mps: 0.2
  path_period_s: 0.1
  agent_reconnect_timeout_s: 5.0
