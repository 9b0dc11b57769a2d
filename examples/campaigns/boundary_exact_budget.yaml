# Issue 18 exact-budget acceptance run: the boundary draw with every slack of the braking chain
# removed, so the stop gap is what the proof leaves over and nothing else.
#   sim.dt_s 0.01 (control period 0.01 s: τ's control-period term is the simulator's tick); the
#   frame delivered exactly at the budget, detection deadline + control period after capture
#   (boundary.frame_delivery_at_budget); no coast (ego.vehicle.coast_decel_mps2 0: the vehicle
#   stops in exactly D_b); speed ratio 1.0 (the ego at v_max_safe, rounded down to 1 mm/s); the
#   replay fault only (the braking draws); revealed at d_det, first frame 0-99.9 % of a period later.
# summary.json "boundary"."tightness".ss lists every stop gap ("stop_gaps_m", draw by draw) and
# how far each lies above the floor (0 m: touching the obstacle's rear face).
#   synsimplex campaign examples/campaigns/boundary_exact_budget.yaml --out campaigns/exact-budget
#   synsimplex campaign examples/campaigns/boundary_exact_budget.yaml --out campaigns/exact-budget-over \
#       --mutate over-speed-1.005            # must collide (docs/experiments.md "Exact budget")
name: boundary-exact-budget
scenario: exp1_in_lane
episodes: 40
seed: 0
architectures: [ss]
set:
  preset: default
  sim.end_when_passed: true
  sim.dt_s: 0.01                    # the control period of τ follows (ScenarioConfig.safety_overrides)
  ego.vehicle.coast_decel_mps2: 0.0 # no rolling resistance helping the brake
  fault.type: replay
  fault.decoy_gap_m: 15.0           # the campaign's far decoy (issue 10.4): does not cover
  safety.adjust_scale: 1.0          # exact LiDAR and pose: no range-error margin
  safety.adjust_offset_m: 0.0
  safety.road_grade_max: 0.0         # the simulated road is flat: the layer states the flat road model, so
  safety.road_relative_grade_max: 0.0
  safety.road_pitch_tolerance_deg: 0.0  #   v_max_safe and the speed governor leave no grade slack (the edge is exact;
                                    #   graded roads: the ray-cast sweeps, docs/detectability.md)
ranges:
  obstacle_distance_m: [80.0, 125.0]
choices:
  sensor: [carla-64, hdl64]
  lidar_rate_hz: [10.0, 20.0]
boundary:
  ego_speed_ratio: [1.0, 1.0]
  obstacle_height_margin_m: [0.0, 0.0]
  obstacle_min_width: true
  lateral_overlap_m: [0.05, 0.5]
  h_min_at_cell_edge: true
  reveal_at_detection_distance: true
  reveal_frame_lag_ratio: [0.0, 0.999]
  frame_delivery_at_budget: true
executor: process
