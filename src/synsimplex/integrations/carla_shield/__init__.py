"""The parts of the CARLA safety-shield agent (docs/integrations.md "CARLA agent"); the public
names are re-exported by :mod:`synsimplex.integrations.carla_agent`, the leaderboard entry point.

* :mod:`.carla_lib` — the optional ``carla`` client module (or None), ``HAVE_CARLA``;
* :mod:`.config` — ``CarlaShieldConfig``, ``CarlaAgentError``;
* :mod:`.controls` — ``VehicleControl`` and the control / frame conversions;
* :mod:`.sweeps` — ``SweepJoiner``: partial sweeps → full frames;
* :mod:`.agent` — ``SafetyShieldAgent`` and its ``ShieldRecord``.
"""
