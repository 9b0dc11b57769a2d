# Fault-regions study, Exp 2 style (docs/beyond-the-paper.md): a parked vehicle in the right adjacent
# lane close to the ego lane. Scene inside the guarantee's premises (see region_exp1.yaml).
#   synsimplex study regions --runs 30 --out results/regions
name: region_exp2
experiment: exp2
description: >-
  Parked car/SUV/van in the right adjacent lane 40-110 m ahead; its inner edge ~ Normal(0.3 m, 0.3 m)
  from the lane boundary, truncated to [-0.5, 1.2] m (negative = encroaching); ML cruise 10-15.4 m/s.
preset: default
runs: 30
architectures: [ml, ps, ss-m2s, ss]

road:
  n_lanes: 3
  lane_width_m: 3.5
  route_length_m: 210.0

ego:
  lane: 1
  cruise_speed_mps: {dist: uniform, low: 10.0, high: 15.4}   # v_max_safe 15.60 m/s at 10 Hz (graded road model with crests and sags, full latency chain, brake ramp; constant slopes only: 16.73; flat: 19.08)
  initial_speed_mps: null
  vehicle: {length_m: 4.8, width_m: 2.0, max_accel_mps2: 3.0, brake_decel_mps2: 7.0, coast_decel_mps2: 0.5}

lidar:
  sensor: carla-64
  x_offset_m: 0.0

obstacles:
  - kind: {dist: choice, values: [car, suv, van]}
    lane: 2
    distance_m: {dist: uniform, low: 40.0, high: 110.0}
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
