# Fault-regions study, Exp 1 style (docs/beyond-the-paper.md): a parked vehicle in the ego lane.
# Every premise of the guarantee holds for the scene itself (LiDAR at 10 Hz, ML cruise speed at or
# below v_max_safe = 15.60 m/s for carla-64 at 10 Hz and h_min 1.0 m (graded road model with crests and sags), obstacle >= 1.0 m high and
# >= 1.8 m wide); the study then injects the region's ML faults (obstacle missed and/or lanes wrong).
#   synsimplex study regions --runs 30 --out results/regions
name: region_exp1
experiment: exp1
description: >-
  Parked car/SUV/van in the ego lane 40-110 m ahead (centre within 0.4 m of the lane centre);
  ML cruise 10-15.4 m/s (<= v_max_safe). The fault regions study decides what the ML layer misses.
preset: default          # LiDAR frames at 10 Hz, no "cruise above v_max_safe" requirement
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
    lane: null
    distance_m: {dist: uniform, low: 40.0, high: 110.0}
    lateral_offset_m: {dist: uniform, low: -0.4, high: 0.4}

safety:
  a_brake_mps2: 7.0
  h_min_m: 1.0

fault:
  type: replay           # region 1 / 2: the paper's injection (replayed obstacle-free actions)

mission: {}

sim:
  dt_s: 0.05
  timeout_s: 40.0
