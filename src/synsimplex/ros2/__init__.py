"""The safety layer as a live ROS 2 node over DDS (Cyclone DDS' Python binding; no ROS
installation): docs/ros2.md.

* :mod:`.msgdefs` — the message definitions (ROS 2 Humble's from rosbags, Autoware's registered).
* :mod:`.idl` — DDS types named as ROS 2 names them, generated from those definitions.
* :mod:`.cloud` — the PointCloud2 fast path (numpy CDR), byte-identical to ROS 2's type.
* :mod:`.params` — the node's parameters (ROS 2 parameter-file conventions) and topics.
* :mod:`.convert` — messages ↔ the layer's inputs and outputs (Control mapping, objects, path).
* :mod:`.monitor` — per-input timeouts and stamp checks (topic_state_monitor's conventions).
* :mod:`.diagnostics`, :mod:`.markers` — the node's DiagnosticArray and MarkerArray.
* :mod:`.bus` — participant, readers and writers; :mod:`.record` — MCAP (ROS 2 profile).
* :mod:`.node` — the node's loop; :mod:`.play` — a log published on the node's topics.
"""
