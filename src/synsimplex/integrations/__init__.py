"""Adapters that put the Synergistic Simplex safety layer around other people's agents.

* :mod:`synsimplex.integrations.gym_shield` — :class:`~synsimplex.integrations.gym_shield.SynergisticSimplexShield`,
  a gymnasium wrapper shielding any policy on a highway-env environment;
* :mod:`synsimplex.integrations.carla_agent` — :class:`~synsimplex.integrations.carla_agent.SafetyShieldAgent`,
  a CARLA leaderboard-style agent wrapping any inner agent (the ``carla`` package is optional).

The submodules are imported on demand (``from synsimplex.integrations.gym_shield import ...``) so
that using one does not pull in the other's dependencies. See docs/integrations.md.
"""

__all__ = ["carla_agent", "gym_shield"]
