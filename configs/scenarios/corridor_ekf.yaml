# The corridor mission with noisy odometry and line-feature EKF localization:
# every robot and the agent localize themselves on the map from their wheel odometry
# and laser; the Brain gets the EKF's pose. Otherwise as corridor.yaml, on the same
# corridor with door recesses (the bare corridor's parallel walls say nothing about the
# position along it). `make demo` runs this scenario; corridor.yaml is the same
# mission on true poses (odometry.pose_source: true, the default).
# The seed paper's corridor mission (Mehta, Arrichiello): the agent walks ~100 m
# (Euclidean) away from the base, round a turn that hides the base, and back; four
# support robots keep it connected. Units: m, s, rad, m/s.
name: corridor_ekf
map: ../maps/corridor_doors.yaml   # corridor.yaml's corridor with door recesses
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
  model: disk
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
warmup_s: 10.0
traffic:
  telemetry_rate_hz: 10.0
  hop_limit: 16
laser:
  period_s: 0.1
  noise_m: 0.005
body:
  diameter_m: 0.12
odometry:
  pose_source: ekf
  # Odometry error (manetd.sim.odometry), after Borenstein's UMBmark: systematic
  # errors dominate real wheel odometry. Both the EKF and the dead reckoning read the
  # same biased, noisy wheels.
  # - systematic, drawn once per robot from the seed (zero-mean Gaussian, these std's):
  #   the effective mean wheel radius is off by sigma_scale = 2 %, so the distance read
  #   is off by that fraction of the distance travelled (and every turn by that fraction
  #   of its angle); the right and left wheel radii differ by sigma_wheel_mismatch =
  #   0.15 %, which on the 0.0885 m axle (body.drive) is a steady heading drift of
  #   0.0015 / 0.0885 = 0.017 rad = 0.97 deg per metre driven;
  # - random, read every tick_s = 0.1 s (manetd.sim.odometry.read_wheels): the distance
  #   a random walk of 2 % after 1 m (0.2 m after 100 m); each wheel speed reading
  #   Gaussian noise of 0.8 % of its value: at 0.2 m/s (0.02 m of wheel travel per tick)
  #   a heading random walk of ~1.0 deg after 1 m travelled (10 deg after 100 m).
  # Dead reckoning alone drifts metres sideways over the corridor: a 1 deg/m drift
  # puts a robot ~0.9 m sideways after 10 m straight (theta L^2 / 2).
  sigma_scale: 0.02
  sigma_wheel_mismatch: 0.0015
  sigma_dist_1m_m: 0.02
  wheel_noise: 0.008
localization:            # manetd.loc.params.LocParams
  odometry:
    # The filter does not know a robot's calibration: its random-walk model is widened
    # to cover the systematic error between two fixes (wheel_frac defaults to
    # odometry.wheel_noise). A bias b L is within one sigma s sqrt(L) while
    # L <= (s / b)^2:
    # - distance: 5 % after 1 m covers a 2 % scale error over 6 m (door jambs, which
    #   fix the position along the corridor, are at most 4.5 m apart on the two walls
    #   together, configs/maps/corridor_doors.yaml);
    # - heading: 2 deg after 1 m covers a 1 deg/m drift over 4 m (the side walls fix
    #   the heading in every scan);
    # - turning: 3 % after 1 rad covers a 2 % scale error of a 90 deg turn.
    sigma_dist_1m_m: 0.05
    sigma_heading_1m_rad: 0.035
    sigma_heading_1rad_rad: 0.03
  laser:
    # The filter models the simulator's laser (laser.noise_m: 5 mm at any range). With
    # the URG-04LX accuracy figure of the defaults (10 mm, 1 % of the range) the line
    # extraction's split tolerance (4 sigma) is 16 cm at 4 m: a 0.3 m deep door recess
    # seen from there merges with its wall into one slanted line that fits no wall,
    # and an accurate filter reported itself lost (health rules 5 and 6).
    sigma_range_m: 0.005
    sigma_range_frac: 0.0
