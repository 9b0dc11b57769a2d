# Issue 20 falsification by search: the boundary spec (boundary_ss.yaml) with the decoy ML detection's gap behind
# the missed obstacle drawn over 0-20 m instead of fixed at 15 m, and the coverage tolerance fixed at the old 1.0 m
# (the planted mutant of issue 18.7: a decoy up to ~2 m behind the missed obstacle covers it; delete that line to
# search the layer's own rule). Every draw is in the envelope, at its edge (docs/experiments.md "Boundary falsification").
#   synsimplex campaign examples/campaigns/search_decoy_ss.yaml --out campaigns/search-cma --search cma --episodes 300
#   synsimplex campaign examples/campaigns/search_decoy_ss.yaml --out campaigns/search-random --search random --episodes 300
#   (docs/experiments.md "Falsification by search"; benchmarks/bench_search.py for the episodes-to-first-collision table)
name: search-decoy-ss
scenario: exp1_in_lane
episodes: 300
seed: 0
architectures: [ss]
set:
  preset: default
  sim.end_when_passed: true
  safety.coverage_depth_tolerance_m: 1.0  # the planted mutant: the old fixed 1.0 m tolerance (issue 18.7)
  sim.frame_delivery_delay_s: 0.05
  safety.adjust_scale: 1.0
  safety.adjust_offset_m: 0.0
ranges:
  obstacle_distance_m: [80.0, 125.0]
  decoy_gap_m: [0.01, 20.0]           # fault.decoy_gap_m: > 0 (0.01 m = touching)
choices:
  sensor: [carla-64, hdl64]
  fault: [replay, drop]
  lidar_rate_hz: [10.0, 20.0]
boundary:
  ego_speed_ratio: [0.97, 1.0]
  obstacle_height_margin_m: [0.0, 0.02]
  obstacle_min_width: true
  lateral_overlap_m: [0.05, 0.5]
  h_min_at_cell_edge: true
  reveal_at_detection_distance: true
  reveal_frame_lag_ratio: [0.0, 0.999]
executor: process
