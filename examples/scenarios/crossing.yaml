# Beyond static obstacles (docs/beyond-the-paper.md): a vehicle crossing the road from the right,
# entering the ego lane laterally in front of the ego, missed by the ML layer (replayed obstacle-free
# actions). Outside the paper's guarantee (Assumption "Static Obstacles"); the ranges were fixed
# before any run and are not tuned to any outcome.
#   synsimplex study dynamic --runs 30 --out results/dynamic
name: crossing
experiment: crossing
description: >-
  A car seen side-on (1.8 m along the road, 4.5 m across, 1.5 m high) starts in the lane right of the
  ego lane 25-90 m ahead, its left edge 0.5-2.5 m from the ego lane, and crosses to the left at
  1-3 m/s; ego 10-15.4 m/s (<= v_max_safe); missed by the ML layer.
preset: default
runs: 30
architectures: [ml, ps, ss-m2s, ss]

road:
  n_lanes: 4             # room on the right for a 4.5 m wide crossing body to start from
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
  - kind: car
    lane: 2
    length_m: 1.8        # a car driving across the road: its width along the road ...
    width_m: 4.5         # ... and its length across it
    height_m: 1.5
    distance_m: {dist: uniform, low: 25.0, high: 90.0}
    inner_edge_offset_m: {dist: uniform, low: 0.5, high: 2.5}   # left edge right of the ego lane boundary
    speed_mps: {dist: uniform, low: 1.0, high: 3.0}
    heading_rad: 1.5707963267948966                             # +pi/2: to the left, across the ego lane

safety:
  a_brake_mps2: 7.0
  h_min_m: 1.0

fault:
  type: replay

mission: {}

sim:
  dt_s: 0.05
  timeout_s: 40.0
