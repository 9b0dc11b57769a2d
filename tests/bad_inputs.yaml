# Bad inputs that must give a clear error, not a traceback (issue 11): each case is a command line
# of `synsimplex`, its exit status and a fragment of its stderr. tests/test_bad_inputs.py runs them
# in-process from the repository root; "{tmp}" in an argument is a fresh temporary folder.
# Add a case: {argv: [...], exit: 2, stderr_contains: "..."}.
- argv: [run, --scenario, exp1, --arch, ps, --set, preset=default, --set, ego.cruise_speed_mps=100]
  exit: 2
  stderr_contains: "ego.cruise_speed_mps can be 100.0 m/s, above ego.vehicle.max_speed_mps"
- argv: [run, --scenario, exp1, --arch, ps, --set, mission.nosuch=1]
  exit: 2
  stderr_contains: "mission: unknown key 'nosuch'"
- argv: [run, --scenario, exp1, --arch, ps, --set, ego.vehicle.brake_dead_time_s=-0.1]
  exit: 2
  stderr_contains: "ego.vehicle.brake_dead_time_s"
- argv: [run, --scenario, exp1, --arch, ps, --set, "safety.h_min_m=[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]"]
  exit: 2
  stderr_contains: "nested more than 32 levels deep"
- argv: [run, --scenario, exp1, --arch, ps, --trace, /proc/synsimplex-no-such-dir/trace.json]
  exit: 2
  stderr_contains: "--trace '/proc/synsimplex-no-such-dir/trace.json': folder"
- argv: [campaign, tests/data/bad_inputs/duplicate_key_campaign.yaml, --out, "{tmp}/c"]
  exit: 2
  stderr_contains: "duplicate key 'name'"
- argv: [campaign, tests/data/bad_inputs/deeply_nested_campaign.yaml, --out, "{tmp}/c"]
  exit: 2
  stderr_contains: "nested more than 32 levels deep"
- argv: [campaign, tests/data/bad_inputs/cruise_above_vehicle_max.yaml, --out, "{tmp}/c"]
  exit: 2
  stderr_contains: "with draw 0 (preset=default, ego.cruise_speed_mps=100): exp1_in_lane.yaml: ego.cruise_speed_mps can be 100.0"
- argv: [campaign, tests/data/bad_inputs/too_many_episodes.yaml, --out, "{tmp}/c"]
  exit: 2
  stderr_contains: "episodes: Input should be less than or equal to 100000"
- argv: [campaign, examples/campaigns/in_envelope_ss.yaml, --out, "{tmp}/c", --episodes, "100000000"]
  exit: 2
  stderr_contains: "--episodes must be in [1, 100000], got 100000000"
- argv: [campaign, examples/campaigns/in_envelope_ss.yaml, --out, /proc/synsimplex-no-such-dir/c, --episodes, "1"]
  exit: 2
  stderr_contains: "--out '/proc/synsimplex-no-such-dir/c': cannot write there"
- argv: [campaign, examples/campaigns/in_envelope_ss.yaml, --out, "{tmp}/c", --search, annealing]
  exit: 2
  stderr_contains: "--search: invalid choice: 'annealing'"
- argv: [campaign, examples/campaigns/in_envelope_ss.yaml, --out, "{tmp}/c", --search, cma, --search-batch, "1"]
  exit: 2
  stderr_contains: "--search-batch must be an integer >= 2, got 1"
- argv: [detectability, --sensor, hdl32, --plot, /proc/synsimplex-no-such-dir/out.png]
  exit: 2
  stderr_contains: "detectability: cannot use '/proc/synsimplex-no-such-dir"
- argv: [paper, --runs, "1", --out, /proc/synsimplex-no-such-dir/results]
  exit: 2
  stderr_contains: "paper: cannot use '/proc/synsimplex-no-such-dir"
- argv: [detect, ../shared/data/nuscenes-demo/LIDAR_TOP.pcd.bin, --sensor, tests/data/bad_inputs/huge_sensor.json, --json]
  exit: 2
  stderr_contains: "n_cols 1000000000 is too large"
- argv: [detectability, --sensor, hdl32, --curve-step, "1e-9"]
  exit: 2
  stderr_contains: "--curve-step must be >= 0.001 m"
