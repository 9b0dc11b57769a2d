"""``AutonomyGraph``: the public face of the fault-graph analysis. It validates the graph
(:mod:`.schema`) and delegates to :mod:`.admissibility`, :mod:`.risk` and :mod:`.plot`
(paper §Method, "ML Layer to Safety Layer Communication"; docs/faultgraph.md).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import networkx as nx

from synsimplex.core.faultgraph import admissibility, schema
from synsimplex.core.faultgraph.circuit import DEFAULT_SAMPLES, MAX_EXACT_EVENTS
from synsimplex.core.faultgraph.compile import compile_circuit
from synsimplex.core.faultgraph.plot import plot_graph
from synsimplex.core.faultgraph.risk import check_evidence, risk_of, risks_of
from synsimplex.core.faultgraph.values import (
    Architecture,
    Edge,
    GraphError,
    GraphReport,
    M2SVerdict,
    Method,
    MonitorInputVerdict,
    NodeClass,
    RiskEstimate,
)


class AutonomyGraph:
    """The dependency DAG of an autonomy stack with one Simplex pair and proposed M2S sources.

    Build it from a file (:meth:`load`, :meth:`from_yaml`, :meth:`from_json`), a dict in the
    docs/design.md schema (:meth:`from_dict`) or code::

        g = AutonomyGraph(
            nodes={"B": 0.0, "D_M": 0.0, "D_S": 0.0, "A": 0.0},
            edges=[("B", "A", 0.3), ("D_M", "A", 0.6)],
            covered="D_M", monitor="D_S", m2s=["B"], m2s_f={"B": 0.5})
        g.verdicts()["B"].verdict              # 'admissible'
        g.risk({"B": 1, "D_M": 1}, "ss").p     # 0.3 + 0.6*0.5 - 0.3*0.6*0.5

    Args:
        nodes: node names (iterable of str or ``(name, p)``) or a mapping name → intrinsic fault
            probability p ∈ [0, 1] (``None`` = 0).
        edges: :class:`Edge`, ``(source, target[, f])`` tuples or ``{"from", "to", "f"}`` mappings;
            f defaults to 1.0 (the deterministic fault tree of Perception Simplex, the
            conservative choice).
        covered: D_M, the ML node covered by the monitor.
        monitor: D_S, the safety-layer node.
        m2s: proposed ML-to-safety sources (each adds the edge source → monitor in ``ss``).
        m2s_f: propagation probability of each proposed edge (default 1.0).
        assumed_fault_free: nodes the analysis may take as fault-free when they are a *shared
            input* of an M2S source and D_M — typically the sensors, under the paper's "No Sensor
            Failure" assumption. Any other common ancestor makes the source inadmissible (below).
        name: a label for reports.

    Raises:
        GraphError: naming the offending item (unknown node, duplicate, self-loop, cycle,
            probability outside [0, 1] / not a number, no unique sink, bad Simplex pair, ...).
    """

    def __init__(
        self,
        nodes: Mapping[str, float | None] | Iterable[str | tuple[str, float]],
        edges: Iterable[Edge | tuple[Any, ...] | Mapping[str, Any]],
        covered: str,
        monitor: str,
        m2s: Iterable[str] = (),
        m2s_f: Mapping[str, float] | None = None,
        *,
        assumed_fault_free: Iterable[str] = (),
        name: str = "",
    ) -> None:
        self.name = str(name)
        self._s = schema.parse_structure(nodes, edges, covered, monitor, m2s, m2s_f, assumed_fault_free, self.name)
        self._classes: dict[str, NodeClass] | None = None
        self._verdicts: dict[str, M2SVerdict] | None = None
        self._inputs: dict[str, MonitorInputVerdict] | None = None

    # -- construction ---------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Any, *, name: str = "") -> "AutonomyGraph":
        """Build from the docs/design.md "Contracts / Graph YAML" schema (already parsed)."""
        return cls(**schema.graph_arguments(data, name=name))

    @classmethod
    def from_yaml_text(cls, text: str, *, name: str = "") -> "AutonomyGraph":
        """Build from YAML text (duplicate keys are an error)."""
        return cls.from_dict(schema.parse_yaml_text(text), name=name)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> "AutonomyGraph":
        """Load a graph YAML file (docs/design.md "Contracts / Graph YAML")."""
        return cls._from_file(Path(path), schema.parse_yaml_text)

    @classmethod
    def from_json(cls, path: str | os.PathLike[str]) -> "AutonomyGraph":
        """Load a graph JSON file (same schema as the YAML)."""
        return cls._from_file(Path(path), schema.parse_json_text)

    @classmethod
    def _from_file(cls, p: Path, parse: Any) -> "AutonomyGraph":
        """Read, parse (``parse(text)``) and build; errors name the file."""
        text = schema.read_graph_file(p)
        try:
            return cls.from_dict(parse(text), name=p.stem)
        except GraphError as exc:
            raise GraphError(f"{p}: {exc}") from exc

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "AutonomyGraph":
        """Load by suffix: ``.json`` as JSON, anything else as YAML."""
        return cls.from_json(path) if Path(path).suffix.lower() == ".json" else cls.from_yaml(path)

    def to_dict(self) -> dict[str, Any]:
        """The graph in the docs/design.md schema (round-trips through :meth:`from_dict`)."""
        s = self._s
        out: dict[str, Any] = {
            "nodes": [n if p == 0.0 else {n: p} for n, p in s.intrinsic.items()],
            "edges": [{"from": e.source, "to": e.target, "f": e.f} for e in s.edges],
            "simplex": {"covered": s.covered, "monitor": s.monitor},
            "m2s": list(s.m2s),
            "m2s_f": dict(s.m2s_f),
        }
        if s.fault_free:
            out["assumed_fault_free"] = sorted(s.fault_free)
        if self.name:
            out["name"] = self.name
        return out

    # -- accessors ------------------------------------------------------------------------------

    @property
    def structure(self) -> schema.GraphStructure:
        """The validated graph every analysis reads (read-only)."""
        return self._s

    @property
    def nodes(self) -> tuple[str, ...]:
        return tuple(self._s.intrinsic)

    @property
    def intrinsic(self) -> dict[str, float]:
        """Intrinsic fault probability per node."""
        return dict(self._s.intrinsic)

    @property
    def edges(self) -> tuple[Edge, ...]:
        """The depend edges of the file (without the proposed M2S edges)."""
        return self._s.edges

    @property
    def covered(self) -> str:
        return self._s.covered

    @property
    def monitor(self) -> str:
        return self._s.monitor

    @property
    def sink(self) -> str:
        """The unique downstream node (Assumption 5)."""
        return self._s.sink

    @property
    def m2s(self) -> tuple[str, ...]:
        return self._s.m2s

    @property
    def m2s_f(self) -> dict[str, float]:
        return dict(self._s.m2s_f)

    @property
    def assumed_fault_free(self) -> frozenset[str]:
        """Shared inputs the admissibility analysis takes as fault-free (e.g. sensors)."""
        return self._s.fault_free

    def to_networkx(self, architecture: Architecture | None = None) -> nx.DiGraph:
        """The file graph (``architecture=None``) or the propagation graph of one architecture,
        edges carrying ``f`` and ``kind`` (``"depend"`` or ``"m2s"``). For ``ml`` the monitor is
        dropped; for ``ss`` rejected (downstream) M2S edges are left out (they would close a cycle)."""
        s = self._s
        g = nx.DiGraph(name=self.name)
        for n, p in s.intrinsic.items():
            if architecture == "ml" and n == s.monitor:
                continue
            g.add_node(n, p=p)
        for e in s.edges:
            if architecture == "ml" and e.target == s.monitor:
                continue
            g.add_edge(e.source, e.target, f=e.f, kind="depend")
        if architecture == "ss":
            for src in self._ss_sources():
                g.add_edge(src, s.monitor, f=s.m2s_f[src], kind="m2s")
        return g

    # -- classification and verdicts (Definition 2, Theorems 2 and 4) ---------------------------

    def classify(self) -> dict[str, NodeClass]:
        """Class of every node relative to D_M (Definition 2), plus "covered" and "monitor"."""
        if self._classes is None:
            self._classes = admissibility.classify(self._s)
        return dict(self._classes)

    def verdicts(self) -> dict[str, M2SVerdict]:
        """The verdict on each proposed M2S source, in the order of ``m2s``."""
        if self._verdicts is None:
            self._verdicts = admissibility.m2s_verdicts(self._s, self.classify())
        return dict(self._verdicts)

    def monitor_inputs(self) -> dict[str, MonitorInputVerdict]:
        """The gate on each ordinary monitor input of the file (docs/faultgraph.md "Classes and verdicts")."""
        if self._inputs is None:
            self._inputs = admissibility.monitor_input_verdicts(self._s, self.classify())
        return dict(self._inputs)

    def _ss_sources(self) -> tuple[str, ...]:
        """M2S sources whose edges enter the SS propagation graph (rejected ones would close a cycle)."""
        return admissibility.ss_sources(self._s, self.classify())

    def warnings(self) -> tuple[str, ...]:
        """Structural remarks that are not errors (M2S edges left out of the SS risk)."""
        return tuple(
            f"M2S source {s!r} is rejected (downstream); its edge is left out of the SS risk."
            for s, v in self.verdicts().items()
            if v.status == "rejected"
        )

    # -- risk (paper Theorem 3 orders the three architectures) ----------------------------------

    def check_evidence(self, evidence: Mapping[str, Any] | None) -> dict[str, int]:
        """Validate evidence ``{node: 0|1}`` (booleans accepted); returns a clean copy."""
        return check_evidence(self._s, evidence)

    def n_events(self, evidence: Mapping[str, Any] | None = None, architecture: Architecture = "ss") -> int:
        """Number of random events exact inference would enumerate (2^n assignments)."""
        return compile_circuit(self._s, architecture, self.check_evidence(evidence), self._ss_sources()).n_events

    def risk(
        self,
        evidence: Mapping[str, Any] | None = None,
        architecture: Architecture = "ss",
        *,
        method: Method = "auto",
        samples: int = DEFAULT_SAMPLES,
        seed: int | None = 0,
        confidence: float = 0.95,
        max_exact_events: int = MAX_EXACT_EVENTS,
    ) -> RiskEstimate:
        """P(sink faulty | do(evidence)) under ``architecture`` (docs/faultgraph.md "How the risk is computed").

        Args:
            evidence: ``{node: 0|1}``, an intervention on the named nodes.
            architecture: ``"ml"``, ``"ps"`` or ``"ss"``.
            method: ``"exact"`` (series/parallel reduction, factoring on shared nodes and
                enumeration of small remainders; error when the work would exceed
                2^``max_exact_events`` assignment evaluations), ``"mc"`` (Monte Carlo) or
                ``"auto"`` (exact within 2^``AUTO_EXACT_EVENT_LIMIT``, else Monte Carlo).
                A sink that depends on no random event after the reduction is always reported
                exactly (also for ``"mc"``).
            samples: Monte Carlo sample count.
            seed: Monte Carlo seed (``None`` = fresh entropy).
            confidence: level of the Monte Carlo Wilson interval, in (0, 1).
        """
        return risk_of(
            self._s, self._ss_sources(), self.check_evidence(evidence), architecture, method=method,
            samples=samples, seed=seed, confidence=confidence, max_exact_events=max_exact_events,
        )

    def risks(self, evidence: Mapping[str, Any] | None = None, **kwargs: Any) -> dict[str, RiskEstimate]:
        """The risk of ``ml``, ``ps`` and ``ss`` (same keyword arguments as :meth:`risk`); when any
        needs Monte Carlo, all are sampled with common random numbers, so PS ≤ SS ≤ ML (Theorem 3)
        holds in the estimates too."""
        return risks_of(self._s, self._ss_sources(), self.check_evidence(evidence), **kwargs)

    def check(self, evidence: Mapping[str, Any] | None = None, **kwargs: Any) -> GraphReport:
        """Classes, verdicts (M2S sources and monitor inputs), the three risk figures and warnings."""
        ev = self.check_evidence(evidence)
        risk = self.risks(ev, **kwargs)
        return GraphReport(
            name=self.name,
            sink=self._s.sink,
            covered=self._s.covered,
            monitor=self._s.monitor,
            classes=self.classify(),
            verdicts=self.verdicts(),
            risk=risk,
            evidence=ev,
            warnings=(*self.warnings(), *admissibility.evidence_warnings(self._s, ev, risk)),
            monitor_inputs=self.monitor_inputs(),
        )

    def plot(self, path: str | os.PathLike[str], report: GraphReport | None = None) -> Path:
        """Draw the DAG coloured by class, the Simplex pair boxed, M2S edges dashed (green =
        admissible, red = inadmissible); writes a PNG (matplotlib, Agg backend)."""
        return plot_graph(self._s, report or self.check(), path)
