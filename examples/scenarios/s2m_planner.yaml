# The S2M planner study (paper §S2M in NuPlan): Exp 1's in-lane obstacle with the "obstacle-existence"
# fault of a *live* planner: the obstacle's detections are dropped (DropDetections), so the planner
# can still replan when the safety layer sends S2M guardrails. The paper reports 29/39 completed runs.
name: s2m_planner
experiment: s2m
description: >-
  Exp 1 geometry; the ML layer never detects the parked car but its planner stays live and replans
  under the safety layer's guardrails (keep-out polygons, speed cap).
preset: paper
runs: 39
architectures: [ml, ps, ss-s2m, ss]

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
    lane: null
    distance_m: {dist: uniform, low: 70.0, high: 110.0}
    lateral_offset_m: {dist: uniform, low: -0.4, high: 0.4}

safety:
  a_brake_mps2: 7.0
  h_min_m: 1.0

fault:
  type: drop

mission: {}

sim:
  dt_s: 0.05
  timeout_s: 40.0
