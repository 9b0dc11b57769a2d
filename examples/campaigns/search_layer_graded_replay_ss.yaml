# Issue 20 on the graded road (issue 18): the layer searched on its braking margin in the graded boundary world —
# boundary_graded_ss.yaml (the layer's default road model: grade 6 %, relative grade 2 %, pitch tolerance 0.5 deg;
# every draw a road grade in +-6 % and a LiDAR pitch in +-1.6458 deg) with the replay fault only and the guarantee's
# own obstacle (the car class: 1.8 m face, h_min at its cell edge + 0-2 cm), so every draw is in the envelope and
# must brake: the robustness is the stop gap, and the downhill draws test the one downhill D_b
# (docs/safety.md "Latency chain and brake profile"; docs/experiments.md "Falsification by search").
#   synsimplex campaign examples/campaigns/search_layer_graded_replay_ss.yaml --out campaigns/search-graded --search cma --episodes 300
name: search-layer-graded-replay-ss
scenario: exp1_in_lane          # parked vehicle in the ego lane, missed by the ML layer
episodes: 300
seed: 0
architectures: [ss]
set:
  preset: default               # no "cruise above v_max_safe" requirement of the paper preset
  sim.end_when_passed: true     # stop once the obstacle is behind the ego: the outcome is settled
  sim.frame_delivery_delay_s: 0.05  # a frame reaches the layer one tick after capture: uses the deadline + control period of τ (0.07 s)
  safety.adjust_scale: 1.0          # no range-error margin: the simulated LiDAR and localisation are exact
  safety.adjust_offset_m: 0.0
ranges:
  obstacle_distance_m: [80.0, 125.0]  # beyond every draw's braking distance at t = 0 (shifted < 3 m to place the reveal)
choices:
  sensor: [carla-64, hdl64]
  fault: [replay]               # braking draws only
  lidar_rate_hz: [10.0, 20.0]
boundary:
  ego_speed_ratio: [0.97, 1.0]
  obstacle_height_margin_m: [0.0, 0.02]
  obstacle_min_width: true
  lateral_overlap_m: [0.05, 0.5]
  h_min_at_cell_edge: true            # h_min = the smallest height with the same d_det (same v_max_safe)
  reveal_at_detection_distance: true  # hidden from the LiDAR until within d_det of its height
  reveal_frame_lag_ratio: [0.0, 0.999]  # the first frame after the reveal comes 0-99.9 % of a period later
  noise_patterns: [all]               # one bounded worst-case sign pattern per draw (24)
  decoy_gap_m: [[0.0, 3.0], [15.0, 15.0]]  # the decoy 0-3 m behind the missed obstacle (sound coverage at its edge), or 15 m
  road_grade: [-0.06, 0.06]           # the layer's road_grade_max (6 %), downhill and uphill
  lidar_pitch_deg: [-1.6458, 1.6458]  # atan(0.02) + 0.5 deg, rounded towards 0 (decimals 3)
executor: process
