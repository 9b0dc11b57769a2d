"""Fault-propagation graphs of an autonomy stack: classification, M2S admissibility, exact risk
(paper §Method, "ML Layer to Safety Layer Communication": Assumptions 4–7, Definition 2,
Theorems 2–4; docs/faultgraph.md; docs/design.md "Contracts / Graph YAML").

Theorem numbers follow the paper: Theorem 2 = Safety of SS under independent M2S use,
Theorem 3 = Comparative Risk Bounds (PS ≤ SS ≤ ML), Theorem 4 = Upstream Use Inadmissibility.

One concern per module:

* :mod:`.values` — names, ``GraphError``, ``Edge``, verdicts, ``RiskEstimate``, ``GraphReport``;
* :mod:`.schema` — the file schema and its validation (``GraphStructure``);
* :mod:`.admissibility` — Definition 2 classes, the M2S verdicts and the monitor-input gate;
* :mod:`.compile` — one architecture's propagation model as a Boolean circuit;
* :mod:`.circuit` — the inference kernels (reduction, factoring, enumeration, Monte Carlo);
* :mod:`.risk` — P(sink faulty | do(evidence)) per architecture, common random numbers;
* :mod:`.plot` — the drawing;
* :mod:`.graph` — ``AutonomyGraph``, the facade.

Model
-----
* Nodes are functions of the stack; each has a binary fault X_v and an optional intrinsic fault
  probability p_v (default 0). Edges are *depend* relations u → v with a propagation probability
  f_uv ∈ [0, 1] (Assumption 4). The graph is a DAG (Assumption 6) with a unique sink (the node,
  other than the monitor, with no outgoing edge; Assumption 5).
* One Simplex pair: the covered ML node D_M and the monitor D_S. The monitor has no outgoing edge;
  it acts through the pair: the pair's output — what D_M's children receive — is faulty only if
  D_M AND D_S are faulty.
* Node fault: X_v = intrinsic_v OR any over parents u of (out_u AND edge u→v propagates), each
  intrinsic fault and each edge propagation an independent Bernoulli event.
* Architectures: ``ml`` — no monitor, out(D_M) = X_{D_M}; ``ps`` — monitor with its own edges from
  the file; ``ss`` — ``ps`` plus the proposed M2S edges source → D_S with probability
  ``m2s_f[source]`` (default 1.0).
* Evidence ``{v: 0|1}`` is an intervention: X_v is fixed, its parents and intrinsic fault no
  longer matter.

Everything the monitor reads is gated: a proposed M2S source or an ordinary monitor input that is
upstream of D_M, or shares a faultable ancestor with it (one not declared ``assumed_fault_free``),
is inadmissible (Theorem 4's argument); an independent M2S source is admissible (Theorem 2); a
downstream one is rejected (it would close a cycle through the pair).
"""

from synsimplex.core.faultgraph import circuit
from synsimplex.core.faultgraph.circuit import (
    AUTO_EXACT_EVENT_LIMIT,
    DEFAULT_SAMPLES,
    MAX_EXACT_EVENTS,
    _LEAF_EVENTS,
    _Circuit,
    _condition,
    _enumerate,
    _exact,
    _monte_carlo,
    _monte_carlo_common,
    _reduce,
    _wilson,
)
from synsimplex.core.faultgraph.graph import AutonomyGraph
from synsimplex.core.faultgraph.schema import TOP_LEVEL_KEYS as _TOP_LEVEL_KEYS
from synsimplex.core.faultgraph.schema import GraphStructure
from synsimplex.core.faultgraph.values import (
    ARCHITECTURES,
    Architecture,
    Edge,
    GraphError,
    GraphReport,
    M2SVerdict,
    Method,
    MonitorInputVerdict,
    NodeClass,
    RiskEstimate,
    Status,
    VerdictName,
)

__all__ = [
    "ARCHITECTURES",
    "AUTO_EXACT_EVENT_LIMIT",
    "Architecture",
    "AutonomyGraph",
    "DEFAULT_SAMPLES",
    "Edge",
    "GraphError",
    "GraphReport",
    "GraphStructure",
    "M2SVerdict",
    "MAX_EXACT_EVENTS",
    "Method",
    "MonitorInputVerdict",
    "NodeClass",
    "RiskEstimate",
    "Status",
    "VerdictName",
]
