"""Value types of the fault-graph analysis: names, errors, verdicts, risk estimates, the report
(docs/faultgraph.md "Output"; docs/design.md "Contracts / Graph YAML")."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from synsimplex.errors import Error

NodeClass = Literal["independent", "upstream", "downstream", "covered", "monitor"]
Architecture = Literal["ml", "ps", "ss"]
#: the three architectures of the fault-graph analysis (paper §Method): no monitor, Perception
#: Simplex, Synergistic Simplex with the proposed M2S edges.
ARCHITECTURES: tuple[Architecture, ...] = ("ml", "ps", "ss")
VerdictName = Literal["admissible", "inadmissible"]
Status = Literal["admissible", "inadmissible", "rejected"]
Method = Literal["auto", "exact", "mc"]


class GraphError(Error, ValueError):
    """Invalid autonomy graph, graph file or evidence; the message names the offending item."""


@dataclass(frozen=True)
class Edge:
    """A depend relation ``source → target``: ``target`` inherits a fault of ``source`` with
    probability ``f`` (Assumption 4)."""

    source: str
    target: str
    f: float = 1.0


@dataclass(frozen=True)
class M2SVerdict:
    """The verdict on one proposed ML-to-safety source (paper Theorems 2 and 4, §Downstream Functions).

    Attributes:
        source: the proposed node.
        node_class: its class relative to D_M (Definition 2, or "covered").
        verdict: ``"admissible"`` or ``"inadmissible"`` (the contract's two values).
        status: ``"admissible"``, ``"inadmissible"`` or ``"rejected"`` (downstream: outside the model).
        theorem: the result the verdict rests on.
        reason: one sentence for humans.
        witness: for inadmissible sources the fault path E ⇝ D_S ⇝ sink (upstream, covered) or the
            cycle source → D_S ⇝ source (downstream), where the step D_S → child stands for the
            pair's output; empty for admissible sources.
        f: the propagation probability of the proposed edge source → D_S.
    """

    source: str
    node_class: NodeClass
    verdict: VerdictName
    status: Status
    theorem: str
    reason: str
    witness: tuple[str, ...]
    f: float

    @property
    def admissible(self) -> bool:
        return self.verdict == "admissible"


@dataclass(frozen=True)
class MonitorInputVerdict:
    """The gate on one ordinary monitor input ``source → D_S`` of the file (paper Theorem 4's argument,
    Assumption 7 "Safety Layer Reliability").

    Attributes:
        source: the parent of the monitor.
        verdict: ``"inadmissible"`` when ``source`` is upstream of D_M or shares a faultable ancestor
            with it (one not declared ``assumed_fault_free``), else ``"admissible"``.
        shared: the faultable inputs common to the monitor (through ``source``) and D_M.
        reason: one sentence for humans, with the computed risks.
        witness: the fault path E ⇝ source → D_S ⇝ sink (empty when admissible).
    """

    source: str
    verdict: VerdictName
    shared: tuple[str, ...]
    reason: str
    witness: tuple[str, ...]

    @property
    def admissible(self) -> bool:
        return self.verdict == "admissible"

    def to_dict(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "shared": list(self.shared), "witness": list(self.witness), "reason": self.reason}


@dataclass(frozen=True)
class RiskEstimate:
    """P(sink faulty | do(evidence)) for one architecture.

    Attributes:
        architecture: ``"ml"``, ``"ps"`` or ``"ss"``.
        p: the probability (exact, or the Monte Carlo point estimate).
        method: ``"exact"`` or ``"monte-carlo"``.
        ci_low, ci_high: the confidence interval (equal to ``p`` when exact).
        confidence: the interval's confidence level (1.0 when exact).
        samples: Monte Carlo sample count (``None`` when exact).
        n_events: number of random events that can still change the sink (after pruning).
    """

    architecture: Architecture
    p: float
    method: Literal["exact", "monte-carlo"]
    ci_low: float
    ci_high: float
    confidence: float
    samples: int | None
    n_events: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "p": self.p,
            "method": self.method,
            "ci": [self.ci_low, self.ci_high],
            "confidence": self.confidence,
            "samples": self.samples,
            "events": self.n_events,
        }


@dataclass(frozen=True)
class GraphReport:
    """Everything ``synsimplex graph check`` reports (docs/design.md "Contracts / Graph YAML")."""

    name: str
    sink: str
    covered: str
    monitor: str
    classes: dict[str, NodeClass]
    verdicts: dict[str, M2SVerdict]
    risk: dict[str, RiskEstimate]
    evidence: dict[str, int]
    warnings: tuple[str, ...] = ()
    monitor_inputs: dict[str, MonitorInputVerdict] = field(default_factory=dict)

    @property
    def all_admissible(self) -> bool:
        """Every proposed M2S source and every ordinary monitor input is admissible."""
        return all(v.admissible for v in self.verdicts.values()) and all(
            v.admissible for v in self.monitor_inputs.values()
        )

    @property
    def exit_code(self) -> int:
        """0 when every proposed M2S source and every monitor input is admissible, else 1 (contract)."""
        return 0 if self.all_admissible else 1

    def to_json_dict(self) -> dict[str, Any]:
        """The contract's JSON object (``classes``, ``verdicts``, ``witness``, ``risk``) plus
        ``status``, ``reasons``, ``risk_details``, ``sink``, ``evidence`` and ``warnings``."""
        return {
            "graph": self.name,
            "sink": self.sink,
            "simplex": {"covered": self.covered, "monitor": self.monitor},
            "classes": dict(self.classes),
            "verdicts": {s: v.verdict for s, v in self.verdicts.items()},
            "witness": {s: list(v.witness) for s, v in self.verdicts.items()},
            "status": {s: v.status for s, v in self.verdicts.items()},
            "reasons": {s: v.reason for s, v in self.verdicts.items()},
            "risk": {a: r.p for a, r in self.risk.items()},
            "risk_details": {a: r.to_dict() for a, r in self.risk.items()},
            "monitor_inputs": {s: v.to_dict() for s, v in self.monitor_inputs.items()},
            "evidence": dict(self.evidence),
            "warnings": list(self.warnings),
        }

