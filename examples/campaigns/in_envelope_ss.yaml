# Issue 5 acceptance campaign: in-envelope episodes under SS (both links) must never collide.
# In-envelope (sim/scenarios.py ScenarioInstance.in_envelope): ego speed <= v_max_safe, obstacle
# height >= h_min (1.0 m) and width >= the 1.8 m the detectability guarantee assumes, noise-free lanes.
# v_max_safe with LiDAR frames at 10-20 Hz (records of the 10,000-draw run of 2026-12-25, main 0aac4f5): carla-64
# 15.6-15.9 m/s, hdl64 22.2-22.5 m/s (on 2026-12-17: 20.9-21.2 and 27.1-27.5). The ego speeds below reach 20.5 m/s,
# so 1,618 of those 10,000 draws (carla-64 only) cruise above v_max_safe: the records label them out of the
# envelope (param_in_envelope false) and they are outside the in-envelope claim (none collided either).
#   synsimplex campaign examples/campaigns/in_envelope_ss.yaml --out campaigns/in-envelope
#   (--episodes 10000 for the full acceptance run; benchmarks/bench_campaign.py for the timing)
name: in-envelope-ss
scenario: exp1_in_lane          # parked vehicle in the ego lane, missed by the ML layer (replay fault)
episodes: 200
seed: 0
architectures: [ss]
set:
  preset: default               # no "cruise above v_max_safe" requirement of the paper preset
  sim.end_when_passed: true     # stop once the obstacle is behind the ego: the outcome is settled
ranges:
  ego_speed_mps: [6.0, 20.5]    # ML cruise speed (= initial speed)
  obstacle_distance_m: [40.0, 110.0]
  obstacle_height_m: [1.0, 3.0]
  obstacle_width_m: [1.8, 2.6]
  lateral_offset_m: [-0.4, 0.4]
choices:
  sensor: [carla-64, hdl64]
  fault: [replay, drop]
  lidar_rate_hz: [10.0, 20.0]   # discrete: v_max_safe is computed once per distinct rate
executor: process
