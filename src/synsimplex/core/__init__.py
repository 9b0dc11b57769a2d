"""Domain-agnostic assurance core (paper §Method; docs/design.md "Core").

* :mod:`synsimplex.core.arbiter` — Algorithm 1, cooperative action selection (``select_action``).
* :mod:`synsimplex.core.actions` — its value types (``Constraint``, ``Check``, ``Verdict``,
  ``Decision``, ``DecisionLog``).
* :mod:`synsimplex.core.faultgraph` — fault-propagation DAGs: classification (Definition 2),
  M2S admissibility (Theorems 2 and 4), exact / Monte Carlo risk ordered by Theorem 3
  (Comparative Risk Bounds).

Nothing here imports AV, LiDAR, mission or simulator code (a test enforces it).
"""

from synsimplex.core.actions import BRANCHES, Check, Constraint, Decision, DecisionLog, Verdict, to_jsonable
from synsimplex.core.arbiter import Arbiter, Deferred, defer, perception_simplex_recompute, select_action
from synsimplex.core.faultgraph import (
    ARCHITECTURES,
    AutonomyGraph,
    Edge,
    GraphError,
    GraphReport,
    M2SVerdict,
    RiskEstimate,
)

__all__ = [
    "ARCHITECTURES",
    "Arbiter",
    "AutonomyGraph",
    "BRANCHES",
    "Check",
    "Constraint",
    "Decision",
    "DecisionLog",
    "Deferred",
    "Edge",
    "GraphError",
    "GraphReport",
    "M2SVerdict",
    "RiskEstimate",
    "Verdict",
    "defer",
    "perception_simplex_recompute",
    "select_action",
    "to_jsonable",
]
