# Issue 20: the layer itself searched on its braking margin: the boundary spec (boundary_ss.yaml, decoy 15 m) with the
# replay fault only, so every draw must brake and the robustness is the stop gap (a drop draw changes lane, and its pass
# clearance is an easier slope for a search; docs/experiments.md "Falsification by search").
#   synsimplex campaign examples/campaigns/search_layer_replay_ss.yaml --out campaigns/search-layer --search cma --episodes 300
# Note: unlike boundary_ss.yaml this spec does not state the flat road model of the flat world, so the layer keeps its
# graded default (a lower v_max_safe: slack at the flat world's edge). The graded world with the layer's default road
# model is search_layer_graded_replay_ss.yaml; the measurements in docs/experiments.md are of this spec as it stands.
name: search-layer-replay-ss
scenario: exp1_in_lane          # parked vehicle in the ego lane, missed by the ML layer
episodes: 300
seed: 0
architectures: [ss]
set:
  preset: default               # no "cruise above v_max_safe" requirement of the paper preset
  sim.end_when_passed: true     # stop once the obstacle is behind the ego: the outcome is settled
  fault.decoy_gap_m: 15.0       # a decoy detection 15 m behind the missed obstacle
  sim.frame_delivery_delay_s: 0.05  # a frame reaches the layer one tick after capture: uses the deadline + control period of τ (0.07 s)
  safety.adjust_scale: 1.0          # no range-error margin: the simulated LiDAR and localisation are exact
  safety.adjust_offset_m: 0.0       #   (the default 0.95 d - 0.1 m would leave 2.0-3.2 m of slack at d_det)
ranges:
  obstacle_distance_m: [80.0, 125.0]  # beyond every draw's braking distance at t = 0 (shifted < 3 m to place the reveal)
choices:
  sensor: [carla-64, hdl64]
  fault: [replay]               # braking draws only: the search minimises the stop gap, not a pass's clearance
  lidar_rate_hz: [10.0, 20.0]
boundary:
  ego_speed_ratio: [0.97, 1.0]
  obstacle_height_margin_m: [0.0, 0.02]
  obstacle_min_width: true
  lateral_overlap_m: [0.05, 0.5]
  h_min_at_cell_edge: true            # h_min = the smallest height with the same d_det (same v_max_safe)
  reveal_at_detection_distance: true  # hidden from the LiDAR until within d_det of its height
  reveal_frame_lag_ratio: [0.0, 0.999]  # the first frame after the reveal comes 0-99.9 % of a period later
executor: process
