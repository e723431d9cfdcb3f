# manetd: a support robot (Khepera III + Hokuyo URG-04LX, olsrd mesh).
# Check with `manetd check-config configs/robot.yaml`; run with
# `manetd run --config /etc/manetd/robot.yaml` (systemd: systemd/manetd.service).
# Units are SI and written in each key's name (m, s, rad, Hz).

node:
  id: r1
  kind: robot                  # base | agent | robot

team:
  base: base
  agent: agent
  roster:                      # every node's mesh address (IPv4 or IPv6)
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
    table: 254                 # olsrd RtTable (main)
    protocol: 100              # olsrd RtProto (configs/olsrd.conf): never 3 (boot)
  link_quality:                # the daemon's link figures for the Brain (polled at 1 Hz)
    source: routing            # olsrd jsoninfo (LQ, NLQ, ETX) or babeld's local interface
    olsrd_jsoninfo: 127.0.0.1:9090
    babeld_local: "[::1]:33123"  # configs/babeld.conf local-port
    signal: true               # nl80211 signal level per station on mesh.interface

beacons:
  port: 7070
  delivery: broadcast          # or unicast
  # The team key: the same secret on every node, root:manetd, mode 640, never committed.
  # Make it once per team (then copy the file to every node): manetd keygen /etc/manetd/team.key
  key_file: /etc/manetd/team.key
  max_datagram_bytes: 512
  max_rate_per_source_hz: 50.0
  inbox_max: 256

control:
  rate_hz: 20.0
  laser_stale_s: 0.5           # no scan newer than this: do not drive blind
  blind: stop                  # stop | creep
  creep_speed_mps: 0.02
  max_obstacles: 16
  obstacle_range_m: 1.5        # laser returns farther than this make no obstacle (>= brain.wall_threshold_m)

drive:                         # calibrate: sources disagree on the axle
  wheel_radius_m: 0.0205
  axle_m: 0.0885
  lookahead_m: 0.05
  wheel_max_radps: 14.6

hardware:
  laser:
    backend: urg
    url: /dev/urg              # stable name from systemd/99-manetd-urg.rules
    rate_hz: 10.0
    max_range_m: 5.6
    mount: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
  base:
    backend: khepera3
    url: /dev/ttyS1            # the KoreBot's serial link to the Khepera III
    khepera:
      baudrate: 115200
      wheel_diameter_m: 0.041
      axle_m: 0.0885
      watchdog_timeout_s: 0.5  # wheels stop without a fresh command
    # the pose a restarted daemon takes up (the unit keeps /run/manetd on restart)
    state_file: /run/manetd/pose-state.json

localization:
  mode: odometry

status:
  socket: /run/manetd/status.sock

recording:                     # own state every tick, MCAP (manetd report); README "Recording"
  enabled: true
  dir: /var/lib/manetd/recordings  # the unit's StateDirectory
  max_total_bytes: 2147483648  # the oldest files go first; 64 MiB or 10 min per file
  min_free_bytes: 268435456    # below: recording stops (logged), control goes on

view: {enabled: true, port: 7072, period_s: 0.5}   # this node's state to the base's team view

# map: /etc/manetd/corridor.yaml   # the known map: walls for the Brain's link prior

initial_pose: {x_m: 2.0, y_m: 0.0, theta_rad: 0.0}   # unless the state file says where it is

brain:
  r_max_m: 22.0
  v_max_mps: 0.2
  beacon_period_s: 0.1         # beacon rate 10 Hz
  neighbour_timeout_s: 1.0
  path_timeout_s: 1.0
  help_fraction: 0.75
  # a link measured lq_stretch (0.9) or better holds at stretch_fraction * r_max_m (default
  # 1.0), not hold_fraction * r_max_m: on a radio that delivers ~100 % up to an abrupt
  # break (a disk: see `manetd links` as a robot drives away) keep the distance hold:
  # stretch_fraction: 0.85
  off_path_policy: between_first_hops
