# Falsification beyond the guarantee: speeds above v_max_safe, low and narrow obstacles, slow or
# sparse LiDARs. Collisions found here are expected outside the envelope; the summary lists each
# with the exact `synsimplex run ...` command that reproduces it. A collision inside the envelope
# under ps / ss-* would be a safety bug (exit status 1).
#   synsimplex campaign examples/campaigns/falsify_out_of_envelope.yaml --out campaigns/falsify
name: falsify-out-of-envelope
scenario: exp1_in_lane
episodes: 100
seed: 1
architectures: [ps, ss-m2s, ss]
set:
  preset: default
ranges:
  ego_speed_mps: [10.0, 30.0]
  obstacle_distance_m: [30.0, 110.0]
  obstacle_height_m: [0.4, 2.0]
  obstacle_width_m: [0.6, 2.2]
  lateral_offset_m: [-0.4, 0.4]
choices:
  sensor: [carla-64, hdl64, hdl32, vlp16]
  lidar_rate_hz: [5.0, 10.0, 20.0]
executor: process
