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
  stderr_contains: "--search: unknown method 'annealing' (choose from cma, tpe, lhs, random)"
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
# --- issue 21: hostile files. "make" lists files tests/data/bad_inputs/makers.py builds in {tmp};
# every exit-2 case must also print exactly one line on stderr.
- argv: [graph, check, "{tmp}/alias_bomb_graph.yaml"]
  make: [alias_bomb_graph.yaml]
  exit: 2
  stderr_contains: "alias_bomb_graph.yaml: YAML anchors and aliases are not accepted at line 2"
- argv: [campaign, "{tmp}/alias_bomb_campaign.yaml", --out, "{tmp}/c"]
  make: [alias_bomb_campaign.yaml]
  exit: 2
  stderr_contains: "alias_bomb_campaign.yaml': YAML anchors and aliases are not accepted"
- argv: [graph, check, "{tmp}/nul_graph.yaml"]
  make: [nul_graph.yaml]
  exit: 2
  stderr_contains: "nul_graph.yaml: not valid YAML text (character #x0000 at position 7"
- argv: [graph, check, "{tmp}/deep_graph.yaml"]
  make: [deep_graph.yaml]
  exit: 2
  stderr_contains: "deep_graph.yaml: nested more than 32 levels deep"
- argv: [graph, check, "{tmp}/deep_graph.json"]
  make: [deep_graph.json]
  exit: 2
  stderr_contains: "deep_graph.json: nested more than 32 levels deep"
- argv: [replay, "{tmp}/dup_t.jsonl", --no-progress]
  make: [dup_t.jsonl]
  exit: 2
  stderr_contains: "dup_t.jsonl line 2: duplicate key 't'"
- argv: [replay, "{tmp}/huge_speed.jsonl", --no-progress]
  make: [huge_speed.jsonl]
  exit: 2
  stderr_contains: "huge_speed.jsonl line 2: ego.speed_mps: an integer of 400 digits"
- argv: [replay, "{tmp}/huge_t.jsonl", --no-progress]
  make: [huge_t.jsonl]
  exit: 2
  stderr_contains: "huge_t.jsonl line 2: t: an integer of 400 digits"
- argv: [replay, "{tmp}/deep_ml.jsonl", --no-progress]
  make: [deep_ml.jsonl]
  exit: 2
  stderr_contains: "deep_ml.jsonl line 2: nested more than 32 levels deep"
- argv: [replay, "{tmp}/front_1e9.jsonl", --no-progress]
  make: [front_1e9.jsonl]
  exit: 2
  stderr_contains: "front_1e9.jsonl line 1: vehicle.front_m (1000000000.0) puts the front bumper"
- argv: [replay, "{tmp}/occlusion_40.jsonl", --no-progress]
  make: [occlusion_40.jsonl]
  exit: 2
  stderr_contains: "occlusion_40.jsonl line 1: vehicle.self_occlusion_m (40.0) would hide the flat ground beyond 6.42 m"
- argv: [replay, "{tmp}/box_2e9.jsonl", --no-progress]
  make: [box_2e9.jsonl]
  exit: 2
  stderr_contains: "box_2e9.jsonl line 2: ml.obstacles[0].size_xyz [2000000000.0, 2000000000.0, 2000000000.0] has a side above 200 m"
- argv: [replay, "{tmp}/ring_1e9.jsonl", --no-progress]
  make: [ring_1e9.jsonl]
  exit: 2
  stderr_contains: "ring_1e9.jsonl line 2: points 'ring.pcd.bin': ring 1000000000 (point 0) names no beam of hdl32"
- argv: [replay, "{tmp}/corrupt_zstd.mcap", --sensor, hdl32, --no-progress]
  make: [corrupt_zstd.mcap]
  exit: 2
  stderr_contains: "corrupt_zstd.mcap: not a readable MCAP file (ZstdError"
- argv: [replay, "{tmp}/deep_ml.mcap", --sensor, hdl32, --no-progress]
  make: [deep_ml.mcap]
  exit: 2
  stderr_contains: "deep_ml.mcap message 0 on /synsimplex/ml: ML message: nested more than 32 levels deep"
- argv: [replay, "{tmp}/huge_ml.mcap", --sensor, hdl32, --no-progress]
  make: [huge_ml.mcap]
  exit: 2
  stderr_contains: "ML message: obstacles.0.center_xyz.0: an integer of 400 digits"
- argv: [replay, "{tmp}/random.bag", --sensor, hdl32, --no-progress]
  make: [random.bag]
  exit: 2
  stderr_contains: "random.bag: not a readable rosbag (UnicodeDecodeError"
- argv: [replay, "{tmp}/victim.mcap", --sensor, hdl32, --no-progress, --foxglove, "{tmp}/victim.mcap"]
  make: [victim.mcap]
  exit: 2
  stderr_contains: "--foxglove is the input"
- argv: [replay, "{tmp}/victim.mcap", --sensor, hdl32, --no-progress, --foxglove, /dev/full]
  make: [victim.mcap]
  exit: 2
  stderr_contains: "cannot write --foxglove '/dev/full': --foxglove exists and is not a regular file"
- argv: [detectability, --sensor, hdl32, --plot, /dev/full]
  exit: 2
  stderr_contains: "cannot use '/dev/full': --plot exists and is not a regular file"
- argv: [campaign, examples/campaigns/in_envelope_ss.yaml, --out, "{tmp}/corrupt_campaign", --episodes, "1"]
  make: [corrupt_campaign]
  exit: 2
  stderr_contains: "records.jsonl is corrupt at line 1"
- argv: [detect, ../shared/data/nuscenes-demo/LIDAR_TOP.pcd.bin, --sensor, hdl32, --self-returns, "1e9", --json]
  exit: 2
  stderr_contains: "--self-returns 1e+09 m exceeds hdl32's first ground return (3.26 m"
- argv: [detect, "{tmp}/shuffled.bin", --sensor, hdl64, --self-returns, "1e9", --json]
  make: [shuffled.bin]
  exit: 2
  stderr_contains: "--self-returns 1e+09 m exceeds hdl64's first ground return"
- argv: [detect, "{tmp}/huge_count.pcd", --sensor, hdl32, --json]
  make: [huge_count.pcd]
  exit: 2
  stderr_contains: "huge_count.pcd': COUNT of field 'rgb' is 1000000000000, more than the file's"
- argv: [paper, --runs, "1", --out, "{tmp}/corrupt_campaign", --resume]
  make: [corrupt_campaign]
  exit: 2
  stderr_contains: "records.jsonl is corrupt at line 1"
- argv: [study, regions, --runs, "1", --out, "{tmp}/corrupt_campaign"]
  make: [corrupt_campaign]
  exit: 2
  stderr_contains: "records.jsonl is corrupt at line 1"
- argv: [replay, "{tmp}/front_40.jsonl", --no-progress]
  make: [front_40.jsonl]
  exit: 2
  stderr_contains: "vehicle.front_m (--vehicle-front) puts the front bumper 39.1 m ahead of the sensor: the safety layer has no safe speed"
- argv: [run, --scenario, exp1, --arch, ps, --set, lidar.noise_pattern=sideways/up]
  exit: 2
  stderr_contains: "unknown lidar.noise_pattern 'sideways/up'"
- argv: [run, --scenario, exp1, --arch, ps, --set, lidar.noise_pattern=near/up, --set, lidar.organized=false]
  exit: 2
  stderr_contains: "lidar.noise_pattern 'near/up' needs lidar.organized: true"
