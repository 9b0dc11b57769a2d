# Exp 2 widened: a parked car in the adjacent lane at a random distance and inner-edge offset
# (negative = encroaching on the ego lane). Compares how often PS, SS(M2S) and SS brake needlessly
# (RCR) and checks that none collides inside the envelope.
#   synsimplex campaign examples/campaigns/exp2_near_lane_m2s.yaml --out campaigns/exp2
name: exp2-near-lane-m2s
scenario: exp2_near_lane
episodes: 100
seed: 0
architectures: [ps, ss-m2s, ss]
set:
  preset: default
ranges:
  ego_speed_mps: [10.0, 20.5]
  obstacle_distance_m: [40.0, 110.0]
  inner_edge_offset_m: [-0.5, 1.2]
choices:
  obstacle_kind: [car, suv, van]
executor: process
