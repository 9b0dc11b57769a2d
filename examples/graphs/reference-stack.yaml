# This project's reference ML stack (src/synsimplex/mission/) with the LiDAR safety layer
# (src/synsimplex/safety/): the safety layer covers the obstacle detector and uses the lane
# detector's output (M2S, zones 1/2/3). Lane detection is independent of obstacle detection
# (no directed path either way), so the M2S use is admissible (Theorem 2): exit status 0.
#   synsimplex graph check examples/graphs/reference-stack.yaml
#   synsimplex graph check examples/graphs/reference-stack.yaml --evidence obstacles=1,lanes=0
#   -> ML = 0.8, PS = SS = 0: when only the obstacle detector is faulty the M2S link changes nothing.
# Intrinsic fault probabilities (per decision) are illustrative, not measured.
name: reference-stack
nodes:
  - lidar
  - camera
  - lanes: 0.01          # lane detector
  - obstacles: 0.05      # obstacle detector: the covered node D_M
  - safety               # the verified LiDAR safety layer: the monitor D_S
  - planner
  - control
edges:
  - {from: camera, to: lanes, f: 0.9}
  - {from: camera, to: obstacles, f: 0.9}
  - {from: lidar, to: obstacles, f: 0.9}
  - {from: lidar, to: safety, f: 1.0}
  - {from: lanes, to: planner, f: 0.8}
  - {from: obstacles, to: planner, f: 0.8}
  - {from: planner, to: control, f: 1.0}
simplex: {covered: obstacles, monitor: safety}
m2s: [lanes]
m2s_f: {lanes: 0.5}
assumed_fault_free: [camera, lidar]   # sensors: the paper's 'No Sensor Failure' assumption
