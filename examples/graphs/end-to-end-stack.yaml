# An end-to-end (query-based) stack: a shared BEV backbone encodes camera and LiDAR, a map head
# decodes lanes, and the agent/obstacle head attends to the map queries (lanes -> obstacles), as
# in UniAD-style models. Lane output is then *upstream* of the covered obstacle output: using it
# in the safety layer is inadmissible (Theorem 4), exit status 1. The LiDAR feeds both the backbone
# and the safety layer without being declared assumed_fault_free: that monitor input is inadmissible too.
# (A backbone that only feeds both heads, without lanes -> obstacles, leaves lanes independent by
# Definition 2, but the backbone is then a shared, faultable input of lanes and obstacles: the
# tool rejects that too — Theorem 4's argument applied to the backbone, "common upstream cause".)
#   synsimplex graph check examples/graphs/end-to-end-stack.yaml --evidence obstacles=1,lanes=1
#   -> PS = 0.8 (lanes -> planner), SS = 0.88: the M2S edge adds the path lanes -> safety -> planner.
name: end-to-end-stack
nodes:
  - lidar
  - camera
  - backbone: 0.01       # shared BEV encoder
  - lanes: 0.01          # map / lane head
  - obstacles: 0.05      # agent / obstacle head: the covered node D_M
  - safety               # the verified LiDAR safety layer: the monitor D_S
  - planner
  - control
edges:
  - {from: camera, to: backbone, f: 0.9}
  - {from: lidar, to: backbone, f: 0.9}
  - {from: lidar, to: safety, f: 1.0}
  - {from: backbone, to: lanes, f: 0.8}
  - {from: backbone, to: obstacles, f: 0.8}
  - {from: lanes, to: obstacles, f: 0.6}
  - {from: lanes, to: planner, f: 0.8}
  - {from: obstacles, to: planner, f: 0.8}
  - {from: planner, to: control, f: 1.0}
simplex: {covered: obstacles, monitor: safety}
m2s: [lanes]
m2s_f: {lanes: 0.5}
