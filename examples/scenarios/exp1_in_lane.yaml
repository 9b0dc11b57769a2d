# Experiment 1 (paper §Experiments Description): a parked vehicle in the ego lane, missed by the ML layer.
# The ML layer's fault is the paper's injection: the nominal actions recorded in the same scenario
# without the obstacle are replayed with the obstacle present (paper §Fault Injection).
name: exp1_in_lane
experiment: exp1
description: >-
  Parked car in the ego lane 70-110 m ahead, missed by the ML layer (replayed obstacle-free actions);
  ML cruise speed 19-23 m/s, above v_max_safe (14.65 m/s for carla-64 at 2 Hz, h_min 1.0 m, graded road model).
preset: paper            # LiDAR frames at 2 Hz; load_scenario checks cruise speed > v_max_safe
runs: 10                 # "Each configuration is evaluated over 10 runs"
architectures: [ml, ps, ss-m2s, ss-s2m, ss]

road:
  n_lanes: 3
  lane_width_m: 3.5
  route_length_m: 210.0  # nominal run ~9-11 s at the sampled cruise speed

ego:
  lane: 1                # middle lane: a free lane on either side
  cruise_speed_mps: {dist: uniform, low: 19.0, high: 23.0}   # 68-83 km/h
  initial_speed_mps: null                                      # starts at its cruise speed
  vehicle: {length_m: 4.8, width_m: 2.0, max_accel_mps2: 3.0, brake_decel_mps2: 7.0, coast_decel_mps2: 0.5}

lidar:
  sensor: carla-64       # CARLA leaderboard LiDAR at the TransFuser++ mount (2.5 m)
  x_offset_m: 0.0        # roof centre

obstacles:
  - kind: car            # 4.5 x 1.8 x 1.5 m
    lane: null           # the ego lane
    distance_m: {dist: uniform, low: 70.0, high: 110.0}        # front bumper -> obstacle rear face at t = 0
    lateral_offset_m: {dist: uniform, low: -0.4, high: 0.4}    # centre offset from the lane centre (+ = left)

safety:                  # SafetyConfig fields (defaults: Perception Simplex's numbers)
  a_brake_mps2: 7.0
  h_min_m: 1.0

fault:
  type: replay

mission: {}              # ReferenceStack config overrides (perception, lanes, planner, control)

sim:
  dt_s: 0.05
  timeout_s: 40.0
