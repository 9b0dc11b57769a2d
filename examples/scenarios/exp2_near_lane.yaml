# Experiment 2 (paper §Experiments Description): a parked vehicle in the adjacent lane, close to the
# ego lane, missed by the ML layer (replayed obstacle-free actions).
name: exp2_near_lane
experiment: exp2
description: >-
  Parked car in the right adjacent lane 70-110 m ahead; its inner edge (the one nearest the ego lane)
  lies ~ Normal(0.3 m, 0.3 m) from the lane boundary, truncated to [-0.5, 1.2] m (negative = encroaching
  into the ego lane, P ~ 16%). ML cruise 19-23 m/s, above v_max_safe.
preset: paper
runs: 10
architectures: [ml, ps, ss-m2s, ss-s2m, ss]

road:
  n_lanes: 3
  lane_width_m: 3.5
  route_length_m: 210.0

ego:
  lane: 1
  cruise_speed_mps: {dist: uniform, low: 19.0, high: 23.0}
  initial_speed_mps: null
  vehicle: {length_m: 4.8, width_m: 2.0, max_accel_mps2: 3.0, brake_decel_mps2: 7.0, coast_decel_mps2: 0.5}

lidar:
  sensor: carla-64
  x_offset_m: 0.0

obstacles:
  - kind: car
    lane: 2                                                    # right of the ego lane
    distance_m: {dist: uniform, low: 70.0, high: 110.0}
    # distance of the obstacle's left edge from the boundary between lanes 1 and 2, + = into lane 2
    inner_edge_offset_m: {dist: normal, mean: 0.3, std: 0.3, low: -0.5, high: 1.2}

safety:
  a_brake_mps2: 7.0
  h_min_m: 1.0

fault:
  type: replay

mission: {}

sim:
  dt_s: 0.05
  timeout_s: 40.0
