name: overspeed
scenario: exp1_in_lane
episodes: 3
architectures: [ps]
set:
  preset: default
  ego.cruise_speed_mps: 100
