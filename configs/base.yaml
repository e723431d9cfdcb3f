# manetd: the base station (a fixed PC: no wheels, no laser; olsrd mesh).
# It beacons its position; the packet-loss logger (systemd/manet-lossd.service)
# runs beside it.

node:
  id: base
  kind: base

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
  # The key manet-lossd verifies the agent's telemetry with (the agent's
  # manet-telemetry signs with it): the agent and the base hold it, no robot.
  # Make it once: manetd keygen /etc/manetd/telemetry.key
  key_file: /etc/manetd/telemetry.key

control:
  rate_hz: 20.0

hardware:
  laser: {backend: none}
  base: {backend: none}

status:
  socket: /run/manetd/status.sock

recording:                     # own state every tick, MCAP (manetd report); README "Recording"
  enabled: true
  dir: /var/lib/manetd/recordings  # the unit's StateDirectory
  max_total_bytes: 2147483648  # the oldest files go first; 64 MiB or 10 min per file
  min_free_bytes: 268435456    # below: recording stops (logged), control goes on

view:                          # the live team view (manetd view on this base)
  port: 7072                   # the nodes' state datagrams arrive here
  http: 0.0.0.0:8080           # the page: http://BASE:8080/ from the base's network

initial_pose: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
