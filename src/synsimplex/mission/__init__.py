"""The ML (mission) layer: the protocol any stack implements and a reference stack.

* :mod:`synsimplex.mission.types` — value types and the ``MissionLayer`` protocol.
* :mod:`synsimplex.mission.stack` — ``ReferenceStack``: perception → planner → controller.
* :mod:`synsimplex.mission.perception`, :mod:`~synsimplex.mission.planner`,
  :mod:`~synsimplex.mission.control` — its parts.
* :mod:`synsimplex.mission.faults` — fault injectors (replay, dropped detections, lanes, crash).

See docs/simulator.md and docs/design.md "Mission layer".
"""
