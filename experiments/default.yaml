# Default configuration of every co-simulation run (akhcfs_sumo.config.Config; units in brackets).
# Each key is documented in src/akhcfs_sumo/config.py; ambiguities of the paper: docs/paper_readings.md.
vehicle:
  length: 5.0              # L of every vehicle [m] (R3)
idm:                       # Table 1 (human drivers, SUMO's IDM)
  accel: 3.79              # a_max [m/s^2]
  decel: 3.5               # b [m/s^2]
  emergency_decel: 9.0     # SUMO emergencyDecel [m/s^2]
  min_gap: 1.08            # d_0 [m]
  tau: 1.22                # T [s]
  v_desired: 39.48         # v_desire [m/s]
  delta: 4.0               # Eq. (23)
av:
  lag_tau: 0.4             # Eq. (22) [s]
  a_bound: 3.0             # Eq. (7) [m/s^2]
  lag_discretisation: euler   # euler | exact (R6)
sim:
  dt: 0.1                  # [s]
  initial_time_headway: 0.6   # [s] (Section 4.1)
  initial_min_gap: 2.0     # floor of the initial gap [m] (R4)
  collision_gap: 0.0       # [m]
  head_prediction: constant_speed   # constant_speed | oracle (lookahead of the hybrids, R5)
  road_margin: 20.0        # [m]
reward:
  v_max: 39.48             # Eq. (8) [m/s] (R9)
  x_max: 100.0             # Eq. (13) [m] (R9)
  t_desire: 0.6            # Eq. (14) [s]
  ttc_threshold: 2.7       # Eq. (11) [s]
  ttc_floor: 0.01          # [s] (R8)
  comfort_scale: max_jerk  # max_jerk | literal (R10)
