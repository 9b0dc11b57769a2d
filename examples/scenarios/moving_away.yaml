# Beyond static obstacles (docs/beyond-the-paper.md): a vehicle in the ego lane driving away from the
# ego along the road, slower than the ego, missed by the ML layer (replayed obstacle-free actions).
# The paper (Assumption "Static Obstacles") says the guarantee still holds: the safety layer brakes as
# if the obstacle were parked where it last saw it, and motion away only adds stopping distance.
#   synsimplex study dynamic --runs 30 --out results/dynamic
name: moving_away
experiment: moving_away
description: >-
  Car/SUV/van in the ego lane 30-90 m ahead driving away along the road at 2-9 m/s (ego 10-15.4 m/s,
  <= v_max_safe), missed by the ML layer.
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
    lane: null
    distance_m: {dist: uniform, low: 30.0, high: 90.0}
    lateral_offset_m: {dist: uniform, low: -0.4, high: 0.4}
    speed_mps: {dist: uniform, low: 2.0, high: 9.0}   # always below the ego's lowest cruise speed
    heading_rad: 0.0                                  # along the road, away from the ego

safety:
  a_brake_mps2: 7.0
  h_min_m: 1.0

fault:
  type: replay

mission: {}

sim:
  dt_s: 0.05
  timeout_s: 40.0
