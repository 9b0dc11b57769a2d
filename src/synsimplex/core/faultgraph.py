"""Fault-propagation graphs of an autonomy stack: classification, M2S admissibility, exact risk
(paper §Method, "ML Layer to Safety Layer Communication": Assumptions 4–7, Definition 2,
Theorems 2–4; DESIGN.md "Core" and "Contracts / Graph YAML").

Theorem numbers follow the paper's order: Theorem 2 = Safety of SS under independent M2S use,
Theorem 3 = Comparative Risk Bounds (PS ≤ SS ≤ ML), Theorem 4 = Upstream Use Inadmissibility.
(DESIGN.md swaps 3 and 4; the names are unambiguous.)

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
  the file (in a PS-conforming stack these come from verified sources; with no fault there the
  monitor is fault-free, Assumption 7); ``ss`` — ``ps`` plus the proposed M2S edges source → D_S
  with probability ``m2s_f[source]`` (default 1.0).
* Evidence ``{v: 0|1}`` is an intervention: X_v is fixed, its parents and intrinsic fault no
  longer matter.

Classification (Definition 2) is relative to D_M in the file graph: *upstream* if a directed
path X ⇝ D_M exists, *downstream* if D_M ⇝ X, *independent* otherwise; D_M is "covered", D_S is
"monitor". Verdict per proposed M2S source: independent → admissible (Theorem 2); upstream →
inadmissible (Theorem 4, witness E ⇝ D_S ⇝ sink); downstream → rejected (the edge would close a
cycle through the pair, outside the model; reported as inadmissible with the cycle as witness);
the covered node itself → inadmissible (common mode: D_M's faults would reach its own monitor).
Verdicts are structural: they do not depend on the probabilities.

Risk P(out_sink = 1 | do(evidence)) is computed exactly by enumerating only the random events that
matter (constant folding of p ∈ {0, 1}, f ∈ {0, 1} and evidence; only events that can still
change the sink), vectorised with numpy in blocks of 2^20 assignments; or by Monte Carlo with a
Wilson score interval for large graphs.
"""

from __future__ import annotations

import json
import math
import os
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import networkx as nx
import numpy as np
import yaml

NodeClass = Literal["independent", "upstream", "downstream", "covered", "monitor"]
Architecture = Literal["ml", "ps", "ss"]
ARCHITECTURES: tuple[Architecture, ...] = ("ml", "ps", "ss")
VerdictName = Literal["admissible", "inadmissible"]
Status = Literal["admissible", "inadmissible", "rejected"]
Method = Literal["auto", "exact", "mc"]

#: ``method="auto"`` computes exactly while the work stays within 2^24 assignment evaluations
#: (what plain enumeration of 24 events costs, ≈ 0.5 s), else switches to Monte Carlo.
AUTO_EXACT_EVENT_LIMIT = 24
#: ``method="exact"`` refuses work beyond 2^28 assignment evaluations (≈ 270 M; ≈ 5 s).
MAX_EXACT_EVENTS = 28
_LEAF_EVENTS = 14  # factoring stops and enumerates once this few events are left
#: default Monte Carlo sample count.
DEFAULT_SAMPLES = 200_000

_BLOCK_BITS = 20  # one numpy block enumerates 2^20 assignments of the "low" events
_TOP_LEVEL_KEYS = ("nodes", "edges", "simplex", "m2s", "m2s_f", "assumed_fault_free", "name", "description")
_EDGE_KEYS = ("from", "to", "f")


class GraphError(ValueError):
    """Invalid autonomy graph, graph file or evidence; the message names the offending item."""


# ----------------------------------------------------------------------------------------------
# value types
# ----------------------------------------------------------------------------------------------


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
    """Everything ``synsimplex graph check`` reports (DESIGN.md "Contracts / Graph YAML")."""

    name: str
    sink: str
    covered: str
    monitor: str
    classes: dict[str, NodeClass]
    verdicts: dict[str, M2SVerdict]
    risk: dict[str, RiskEstimate]
    evidence: dict[str, int]
    warnings: tuple[str, ...] = ()

    @property
    def all_admissible(self) -> bool:
        return all(v.admissible for v in self.verdicts.values())

    @property
    def exit_code(self) -> int:
        """0 when every proposed M2S source is admissible, else 1 (contract)."""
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
            "evidence": dict(self.evidence),
            "warnings": list(self.warnings),
        }


# ----------------------------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------------------------


def _check_prob(where: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        kind = "a string" if isinstance(value, str) else f"a {type(value).__name__}"
        raise GraphError(f"{where} must be a number in [0, 1], got {value!r} ({kind})")
    v = float(value)
    if not math.isfinite(v) or not 0.0 <= v <= 1.0:
        raise GraphError(f"{where} must be a number in [0, 1], got {value!r}")
    return v


def _check_name(where: str, value: Any) -> str:
    if not isinstance(value, str):
        hint = ""
        if isinstance(value, (bool, int, float)) or value is None:
            hint = " (YAML reads unquoted yes/no/on/off/true/false/null as booleans or null and digits as numbers: quote the name)"
        raise GraphError(f"{where} must be a node name (a string), got {value!r}{hint}")
    if not value.strip():
        raise GraphError(f"{where} must be a non-empty node name, got {value!r}")
    return value


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys (plain PyYAML keeps the last silently)."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    loader.flatten_mapping(node)
    out: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in out
        except TypeError as exc:
            raise GraphError(f"unhashable mapping key {key!r} at line {key_node.start_mark.line + 1}") from exc
        if duplicate:
            raise GraphError(f"duplicate key {key!r} at line {key_node.start_mark.line + 1}, column {key_node.start_mark.column + 1}")
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def _format_path(path: Sequence[str]) -> str:
    return " -> ".join(path)


# ----------------------------------------------------------------------------------------------
# the compiled propagation circuit (shared by exact enumeration and Monte Carlo)
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Circuit:
    """Node faults as Boolean functions of the independent random events that matter.

    ``ops`` are evaluated in order; each writes one slot: ``("or", terms)`` with terms
    ``(parent_slot | -1, event | -1)`` meaning (parent AND event), or ``("and", (a, b))``.
    ``sink_const`` is the sink's value when it does not depend on any event; ``sink_prob`` its
    exact probability when the reduction (:func:`_reduce`) collapsed the whole circuit.
    """

    probs: np.ndarray
    labels: tuple[str, ...]
    ops: tuple[tuple[str, tuple[Any, ...]], ...]
    sink_slot: int
    sink_const: bool | None
    sink_prob: float | None = None

    @property
    def n_events(self) -> int:
        return int(self.probs.size)

    def evaluate(self, bits: Sequence[Any]) -> Any:
        """Sink value for event values ``bits[j]`` (arrays or scalars of bool, broadcastable)."""
        slots: list[Any] = [None] * len(self.ops)
        for i, (kind, payload) in enumerate(self.ops):
            if kind == "and":
                a, b = payload
                slots[i] = slots[a] & slots[b]
                continue
            acc = None
            for parent, event in payload:
                if parent >= 0 and event >= 0:
                    term = slots[parent] & bits[event]
                elif parent >= 0:
                    term = slots[parent]
                else:
                    term = bits[event]
                acc = term if acc is None else (acc | term)
            slots[i] = acc
        return slots[self.sink_slot]


def _reduce(circuit: _Circuit) -> _Circuit:
    """Series/parallel reduction: collapse every sub-circuit that is a single independent Bernoulli.

    A slot is *pure* when it is an OR of terms whose events are used nowhere else: pure events,
    or (pure parent used only by this term) AND event — then its value is one Bernoulli with
    q = 1 − Π(1 − q_term), q_term = q_parent · f. An AND of two pure slots used only there is
    pure with q_a · q_b. A pure slot used by several terms becomes one shared event. Only
    reconvergent structure (a slot whose value several paths share) is left for enumeration, so
    tree-shaped stacks need no enumeration at all. Exact: it only regroups independent events.
    """
    if circuit.sink_const is not None:
        return circuit
    fanout = [0] * len(circuit.ops)
    for kind, payload in circuit.ops:
        if kind == "and":
            for a in payload:
                fanout[a] += 1
        else:
            for parent, _event in payload:
                if parent >= 0:
                    fanout[parent] += 1
    old_probs, old_labels = circuit.probs, circuit.labels
    pure: dict[int, tuple[float, str]] = {}  # old slot -> (q, label), not materialized
    new_slot: dict[int, int] = {}  # old slot -> slot in the reduced circuit
    ops: list[tuple[str, tuple[Any, ...]]] = []
    probs: list[float] = []
    labels: list[str] = []

    def new_event(q: float, label: str) -> int:
        probs.append(q)
        labels.append(label)
        return len(probs) - 1

    def materialize(old: int) -> int:
        if old not in new_slot:  # a pure slot used several times: one shared event
            q, label = pure[old]
            ops.append(("or", ((-1, new_event(q, label)),)))
            new_slot[old] = len(ops) - 1
        return new_slot[old]

    for i, (kind, payload) in enumerate(circuit.ops):
        if kind == "and":
            a, b = payload
            if a in pure and b in pure and fanout[a] == 1 and fanout[b] == 1:
                pure[i] = (pure[a][0] * pure[b][0], f"({pure[a][1]} & {pure[b][1]})")
                continue
            ops.append(("and", (materialize(a) if a in pure else new_slot[a], materialize(b) if b in pure else new_slot[b])))
            new_slot[i] = len(ops) - 1
            continue
        merged: list[tuple[float, str]] = []
        kept: list[tuple[int, int]] = []
        for parent, event in payload:
            q_edge = float(old_probs[event]) if event >= 0 else 1.0
            l_edge = old_labels[event] if event >= 0 else ""
            if parent < 0:
                merged.append((q_edge, l_edge))
            elif parent in pure and fanout[parent] == 1:
                q_par, l_par = pure[parent]
                merged.append((q_par * q_edge, f"({l_par} & {l_edge})" if l_edge else l_par))
            else:
                src = materialize(parent) if parent in pure else new_slot[parent]
                kept.append((src, new_event(q_edge, l_edge) if event >= 0 else -1))
        q_or = 1.0 - math.prod(1.0 - q for q, _l in merged) if merged else 0.0
        l_or = " | ".join(l for _q, l in merged)
        if not kept:
            pure[i] = (q_or, l_or if len(merged) == 1 else f"({l_or})")
            continue
        terms = list(kept)
        if merged:
            terms.append((-1, new_event(q_or, l_or)))
        ops.append(("or", tuple(terms)))
        new_slot[i] = len(ops) - 1
    sink = circuit.sink_slot
    if sink in pure:
        return _Circuit(np.zeros(0), (), (), -1, None, min(1.0, max(0.0, pure[sink][0])))
    return _Circuit(np.asarray(probs, dtype=float), tuple(labels), tuple(ops), new_slot[sink], None)


def _condition(circuit: _Circuit, event: int, value: bool) -> _Circuit:
    """The circuit with one event fixed: constant folding, dead-slot removal, event renumbering,
    then :func:`_reduce` again (the pivot step of factoring)."""
    const: dict[int, bool] = {}
    alias: dict[int, int] = {}
    kept: dict[int, tuple[str, tuple[Any, ...]]] = {}

    def resolve(x: int) -> int:
        while x in alias:
            x = alias[x]
        return x

    for i, (kind, payload) in enumerate(circuit.ops):
        if kind == "and":
            a, b = resolve(payload[0]), resolve(payload[1])
            ca, cb = const.get(a), const.get(b)
            if ca is False or cb is False:
                const[i] = False
            elif ca is True and cb is True:
                const[i] = True
            elif ca is True:
                alias[i] = b
            elif cb is True:
                alias[i] = a
            else:
                kept[i] = ("and", (a, b))
            continue
        terms: list[tuple[int, int]] = []
        one = False
        for parent, ev in payload:
            if ev == event:
                if not value:
                    continue
                ev = -1
            if parent >= 0:
                parent = resolve(parent)
                pv = const.get(parent)
                if pv is False:
                    continue
                if pv is True:
                    parent = -1
            if parent < 0 and ev < 0:
                one = True
                break
            terms.append((parent, ev))
        if one:
            const[i] = True
        elif not terms:
            const[i] = False
        elif len(terms) == 1 and terms[0][1] < 0:
            alias[i] = terms[0][0]
        else:
            kept[i] = ("or", tuple(terms))
    sink = resolve(circuit.sink_slot)
    if sink in const:
        return _Circuit(np.zeros(0), (), (), -1, const[sink])
    live: set[int] = set()
    stack = [sink]
    while stack:
        i = stack.pop()
        if i in live:
            continue
        live.add(i)
        kind, payload = kept[i]
        stack.extend(payload if kind == "and" else [p for p, _e in payload if p >= 0])
    slot_of: dict[int, int] = {}
    event_of: dict[int, int] = {}
    ops: list[tuple[str, tuple[Any, ...]]] = []
    for i in sorted(live):
        kind, payload = kept[i]
        if kind == "and":
            ops.append(("and", (slot_of[payload[0]], slot_of[payload[1]])))
        else:
            ops.append(("or", tuple(
                (slot_of[p] if p >= 0 else -1, event_of.setdefault(e, len(event_of)) if e >= 0 else -1)
                for p, e in payload
            )))
        slot_of[i] = len(ops) - 1
    order = sorted(event_of, key=event_of.__getitem__)
    probs = circuit.probs[order] if order else np.zeros(0)
    labels = tuple(circuit.labels[e] for e in order)
    return _reduce(_Circuit(np.asarray(probs, dtype=float), labels, tuple(ops), slot_of[sink], None))


class _BudgetExceeded(Exception):
    pass


def _pivot(circuit: _Circuit) -> int:
    """The event to condition on: preferably a lone event of a widely shared slot (fixing it to 1
    makes that slot constant for all its users)."""
    fanout = [0] * len(circuit.ops)
    for kind, payload in circuit.ops:
        for parent in (payload if kind == "and" else [p for p, _e in payload]):
            if parent >= 0:
                fanout[parent] += 1
    best, best_score = 0, -1.0
    for i, (kind, payload) in enumerate(circuit.ops):
        if kind != "or":
            continue
        for parent, ev in payload:
            if ev >= 0:
                score = 2.0 * fanout[i] + (1.0 if parent < 0 else 0.0) + (1.0 if len(payload) == 1 else 0.0)
                if score > best_score:
                    best, best_score = ev, score
    return best


def _exact(circuit: _Circuit, max_log2_work: int) -> float:
    """Exact P(sink): factoring (condition on a pivot event, reduce again) down to small circuits,
    which are enumerated. Never costs more than plain enumeration of all events; raises
    :class:`_BudgetExceeded` past 2^max_log2_work assignment evaluations."""
    budget = [float(2**max_log2_work)]

    def spend(amount: float) -> None:
        budget[0] -= amount
        if budget[0] < 0:
            raise _BudgetExceeded

    def solve(c: _Circuit) -> float:
        if c.sink_const is not None:
            return float(c.sink_const)
        if c.sink_prob is not None:
            return c.sink_prob
        k = c.n_events
        if k <= _LEAF_EVENTS:
            spend(2.0**k)
            return _enumerate(c)
        # a pivot step (two reductions in Python) costs about as much as ~256 numpy assignment
        # evaluations per op: measured on 2 cores, keeps the budget a proxy for wall time
        spend(256.0 * (len(c.ops) + k))
        e = _pivot(c)
        q = float(c.probs[e])
        return q * solve(_condition(c, e, True)) + (1.0 - q) * solve(_condition(c, e, False))

    return min(1.0, max(0.0, solve(circuit)))


def _wilson(successes: int, n: int, confidence: float) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion."""
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p_hat = successes / n
    denom = 1.0 + z * z / n
    centre = (p_hat + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p_hat * (1.0 - p_hat) / n + z * z / (4.0 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


# ----------------------------------------------------------------------------------------------
# the graph
# ----------------------------------------------------------------------------------------------


class AutonomyGraph:
    """The dependency DAG of an autonomy stack with one Simplex pair and proposed M2S sources.

    Build it from a file (:meth:`load`, :meth:`from_yaml`, :meth:`from_json`), a dict in the
    DESIGN.md schema (:meth:`from_dict`) or code::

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
        self._intrinsic = self._parse_nodes(nodes)
        self._edges = self._parse_edges(edges)
        self._covered = _check_name("simplex.covered", covered)
        self._monitor = _check_name("simplex.monitor", monitor)
        for role, node in (("covered", self._covered), ("monitor", self._monitor)):
            if node not in self._intrinsic:
                raise GraphError(f"simplex.{role}: unknown node {node!r} (not in nodes)")
        if self._covered == self._monitor:
            raise GraphError(f"simplex: covered and monitor must be different nodes, both are {self._covered!r}")

        graph = nx.DiGraph()
        graph.add_nodes_from(self._intrinsic)
        for e in self._edges:
            graph.add_edge(e.source, e.target, f=e.f)
        self._graph = graph
        self._check_structure()
        self._m2s, self._m2s_f = self._parse_m2s(m2s, m2s_f)
        self._fault_free = self._parse_fault_free(assumed_fault_free)
        self._classes: dict[str, NodeClass] | None = None
        self._verdicts: dict[str, M2SVerdict] | None = None

    # -- construction ---------------------------------------------------------------------------

    @staticmethod
    def _parse_nodes(nodes: Any) -> dict[str, float]:
        out: dict[str, float] = {}

        def add(where: str, name: Any, p: Any) -> None:
            node = _check_name(where, name)
            if node in out:
                raise GraphError(f"{where}: duplicate node name {node!r}")
            out[node] = 0.0 if p is None else _check_prob(f"{where} ({node}) intrinsic fault probability", p)

        if isinstance(nodes, Mapping):
            for name, p in nodes.items():
                add(f"nodes[{name!r}]", name, p)
        elif isinstance(nodes, (str, bytes)) or not isinstance(nodes, Iterable):
            raise GraphError(f"nodes must be a list of names (or {{name: p}} entries) or a mapping name -> p, got {nodes!r}")
        else:
            for i, item in enumerate(nodes):
                where = f"nodes[{i}]"
                if isinstance(item, Mapping):
                    if len(item) != 1:
                        raise GraphError(f"{where} must be a name or a single {{name: p}} entry, got {dict(item)!r}")
                    ((name, p),) = item.items()
                    add(where, name, p)
                elif isinstance(item, tuple) and len(item) == 2:
                    add(where, item[0], item[1])
                else:
                    add(where, item, None)
        if not out:
            raise GraphError("nodes is empty: the graph needs at least the covered node, the monitor and a sink")
        return out

    def _parse_edges(self, edges: Any) -> tuple[Edge, ...]:
        if edges is None:
            edges = []
        if isinstance(edges, (str, bytes, Mapping)) or not isinstance(edges, Iterable):
            raise GraphError(f"edges must be a list of {{from, to, f}} entries, got {edges!r}")
        out: list[Edge] = []
        seen: dict[tuple[str, str], int] = {}
        for i, item in enumerate(edges):
            where = f"edges[{i}]"
            if isinstance(item, Edge):
                src, dst, f = item.source, item.target, item.f
            elif isinstance(item, Mapping):
                unknown = [k for k in item if k not in _EDGE_KEYS]
                if unknown:
                    raise GraphError(f"{where}: unknown key(s) {unknown} (expected from, to, f)")
                for key in ("from", "to"):
                    if key not in item:
                        raise GraphError(f"{where}: missing {key!r}")
                src, dst, f = item["from"], item["to"], item.get("f", 1.0)
            elif isinstance(item, tuple) and len(item) in (2, 3):
                src, dst = item[0], item[1]
                f = item[2] if len(item) == 3 else 1.0
            else:
                raise GraphError(f"{where} must be {{from: A, to: B, f: p}}, got {item!r}")
            src = _check_name(f"{where}.from", src)
            dst = _check_name(f"{where}.to", dst)
            label = f"{where} ({src} -> {dst})"
            for node in (src, dst):
                if node not in self._intrinsic:
                    raise GraphError(f"{label}: unknown node {node!r} (not in nodes)")
            if src == dst:
                raise GraphError(f"{label}: self-loop on {src!r} (the dependency graph must be acyclic, Assumption 6)")
            fv = _check_prob(f"{label}.f", f)
            if (src, dst) in seen:
                raise GraphError(f"{label}: duplicate edge (already edges[{seen[(src, dst)]}])")
            seen[(src, dst)] = i
            out.append(Edge(src, dst, fv))
        return tuple(out)

    def _check_structure(self) -> None:
        g, cov, mon = self._graph, self._covered, self._monitor
        try:
            cycle = nx.find_cycle(g)
        except nx.NetworkXNoCycle:
            cycle = None
        if cycle:
            path = [u for u, _v in cycle] + [cycle[0][0]]
            raise GraphError(f"the graph has a cycle: {_format_path(path)} (the dependency graph must be acyclic, Assumption 6)")
        out_of_monitor = sorted(g.successors(mon))
        if out_of_monitor:
            raise GraphError(
                f"monitor {mon!r} has outgoing edge(s) to {out_of_monitor}: the monitor acts only through the "
                f"Simplex pair (its output replaces {cov!r}'s), remove these edges"
            )
        below = nx.descendants(g, cov) | {cov}
        for parent in g.predecessors(mon):
            if parent in below:
                via = "is the covered node" if parent == cov else f"is downstream of the covered node {cov!r}"
                raise GraphError(
                    f"edge {parent} -> {mon}: {parent!r} {via}, so the monitor would depend on what it "
                    f"checks (a cycle through the Simplex pair); list it under m2s to get its verdict instead"
                )
        sinks = sorted(v for v in g.nodes if v != mon and g.out_degree(v) == 0)
        if len(sinks) != 1:
            raise GraphError(
                f"the graph needs a unique downstream sink (Assumption 5: every maximal path ends at one node), "
                f"found {len(sinks)} nodes without outgoing edges (monitor excluded): {sinks}"
            )
        self._sink = sinks[0]

    def _parse_fault_free(self, names: Any) -> frozenset[str]:
        if names is None:
            return frozenset()
        if isinstance(names, (str, bytes)) or not isinstance(names, Iterable):
            raise GraphError(f"assumed_fault_free must be a list of node names, got {names!r}")
        out = set()
        for item in names:
            n = _check_name("assumed_fault_free item", item)
            if n not in self._intrinsic:
                raise GraphError(f"assumed_fault_free: unknown node {n!r} (not in nodes)")
            if self._intrinsic[n] > 0:
                raise GraphError(
                    f"assumed_fault_free: node {n!r} has an intrinsic fault probability {self._intrinsic[n]!r} > 0"
                )
            if n in (self._covered, self._monitor):
                raise GraphError(f"assumed_fault_free: {n!r} is part of the Simplex pair")
            out.add(n)
        return frozenset(out)

    @property
    def assumed_fault_free(self) -> frozenset[str]:
        """Shared inputs the admissibility analysis takes as fault-free (e.g. sensors)."""
        return self._fault_free

    def _parse_m2s(self, m2s: Any, m2s_f: Any) -> tuple[tuple[str, ...], dict[str, float]]:
        if m2s is None:
            m2s = ()
        if isinstance(m2s, (str, bytes, Mapping)) or not isinstance(m2s, Iterable):
            raise GraphError(f"m2s must be a list of node names, got {m2s!r}")
        sources: list[str] = []
        for i, item in enumerate(m2s):
            where = f"m2s[{i}]"
            src = _check_name(where, item)
            if src not in self._intrinsic:
                raise GraphError(f"{where}: unknown node {src!r} (not in nodes)")
            if src == self._monitor:
                raise GraphError(f"{where}: {src!r} is the monitor itself (an M2S edge {src} -> {src} is a self-loop)")
            if src in sources:
                raise GraphError(f"{where}: duplicate M2S source {src!r}")
            if self._graph.has_edge(src, self._monitor):
                raise GraphError(
                    f"{where}: {src!r} already feeds the monitor through edges ({src} -> {self._monitor}); "
                    f"an M2S proposal adds that edge, so list it in one place only"
                )
            sources.append(src)
        probs = {s: 1.0 for s in sources}
        if m2s_f is not None:
            if not isinstance(m2s_f, Mapping):
                raise GraphError(f"m2s_f must be a mapping source -> f, got {m2s_f!r}")
            for key, f in m2s_f.items():
                src = _check_name(f"m2s_f key {key!r}", key)
                if src not in probs:
                    raise GraphError(f"m2s_f[{src!r}]: {src!r} is not a proposed M2S source (m2s = {sources})")
                probs[src] = _check_prob(f"m2s_f[{src!r}]", f)
        return tuple(sources), probs

    @classmethod
    def from_dict(cls, data: Any, *, name: str = "") -> "AutonomyGraph":
        """Build from the DESIGN.md "Contracts / Graph YAML" schema (already parsed)."""
        if not isinstance(data, Mapping):
            raise GraphError(f"the graph must be a mapping with keys nodes, edges, simplex, m2s, got {type(data).__name__}")
        unknown = [k for k in data if k not in _TOP_LEVEL_KEYS]
        if unknown:
            raise GraphError(f"unknown top-level key(s) {unknown} (expected {', '.join(_TOP_LEVEL_KEYS)})")
        for key in ("nodes", "simplex"):
            if key not in data:
                raise GraphError(f"missing required key {key!r}")
        simplex = data["simplex"]
        if not isinstance(simplex, Mapping):
            raise GraphError(f"simplex must be a mapping {{covered: D_M, monitor: D_S}}, got {simplex!r}")
        extra = [k for k in simplex if k not in ("covered", "monitor")]
        if extra:
            raise GraphError(f"simplex: unknown key(s) {extra} (expected covered, monitor)")
        if "covered" not in simplex:
            raise GraphError(f"simplex.covered is missing: the monitor {simplex.get('monitor')!r} must cover an ML node")
        if "monitor" not in simplex:
            raise GraphError(f"simplex.monitor is missing: the covered node {simplex.get('covered')!r} needs a monitor")
        label = data.get("name", name)
        return cls(
            data["nodes"],
            data.get("edges") or [],
            simplex["covered"],
            simplex["monitor"],
            data.get("m2s") or [],
            data.get("m2s_f"),
            assumed_fault_free=data.get("assumed_fault_free") or (),
            name=str(label) if label is not None else "",
        )

    @classmethod
    def from_yaml_text(cls, text: str, *, name: str = "") -> "AutonomyGraph":
        """Build from YAML text (duplicate keys are an error)."""
        try:
            data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
            raise GraphError(f"malformed YAML{where}: {exc.problem or exc}") from exc
        except yaml.YAMLError as exc:
            raise GraphError(f"malformed YAML: {exc}") from exc
        if data is None:
            raise GraphError("the graph file is empty")
        return cls.from_dict(data, name=name)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> "AutonomyGraph":
        """Load a graph YAML file (DESIGN.md "Contracts / Graph YAML")."""
        p = Path(path)
        text = cls._read(p)
        try:
            return cls.from_yaml_text(text, name=p.stem)
        except GraphError as exc:
            raise GraphError(f"{p}: {exc}") from exc

    @classmethod
    def from_json(cls, path: str | os.PathLike[str]) -> "AutonomyGraph":
        """Load a graph JSON file (same schema as the YAML)."""
        p = Path(path)
        text = cls._read(p)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise GraphError(f"{p}: malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from exc
        try:
            return cls.from_dict(data, name=p.stem)
        except GraphError as exc:
            raise GraphError(f"{p}: {exc}") from exc

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "AutonomyGraph":
        """Load by suffix: ``.json`` as JSON, anything else as YAML."""
        return cls.from_json(path) if Path(path).suffix.lower() == ".json" else cls.from_yaml(path)

    @staticmethod
    def _read(p: Path) -> str:
        if not p.exists():
            raise GraphError(f"graph file not found: {p}")
        if not p.is_file():
            raise GraphError(f"graph path is not a file: {p}")
        try:
            return p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise GraphError(f"cannot read graph file {p}: {exc}") from exc

    def to_dict(self) -> dict[str, Any]:
        """The graph in the DESIGN.md schema (round-trips through :meth:`from_dict`)."""
        nodes: list[Any] = [n if p == 0.0 else {n: p} for n, p in self._intrinsic.items()]
        out: dict[str, Any] = {
            "nodes": nodes,
            "edges": [{"from": e.source, "to": e.target, "f": e.f} for e in self._edges],
            "simplex": {"covered": self._covered, "monitor": self._monitor},
            "m2s": list(self._m2s),
            "m2s_f": dict(self._m2s_f),
        }
        if self._fault_free:
            out["assumed_fault_free"] = sorted(self._fault_free)
        if self.name:
            out["name"] = self.name
        return out

    # -- accessors ------------------------------------------------------------------------------

    @property
    def nodes(self) -> tuple[str, ...]:
        return tuple(self._intrinsic)

    @property
    def intrinsic(self) -> dict[str, float]:
        """Intrinsic fault probability per node."""
        return dict(self._intrinsic)

    @property
    def edges(self) -> tuple[Edge, ...]:
        """The depend edges of the file (without the proposed M2S edges)."""
        return self._edges

    @property
    def covered(self) -> str:
        return self._covered

    @property
    def monitor(self) -> str:
        return self._monitor

    @property
    def sink(self) -> str:
        """The unique downstream node (Assumption 5)."""
        return self._sink

    @property
    def m2s(self) -> tuple[str, ...]:
        return self._m2s

    @property
    def m2s_f(self) -> dict[str, float]:
        return dict(self._m2s_f)

    def to_networkx(self, architecture: Architecture | None = None) -> nx.DiGraph:
        """The file graph (``architecture=None``) or the propagation graph of one architecture,
        edges carrying ``f`` and ``kind`` (``"depend"`` or ``"m2s"``). For ``ml`` the monitor is
        dropped; for ``ss`` rejected (downstream) M2S edges are left out (they would close a cycle)."""
        g = nx.DiGraph(name=self.name)
        for n, p in self._intrinsic.items():
            if architecture == "ml" and n == self._monitor:
                continue
            g.add_node(n, p=p)
        for e in self._edges:
            if architecture == "ml" and e.target == self._monitor:
                continue
            g.add_edge(e.source, e.target, f=e.f, kind="depend")
        if architecture == "ss":
            for src in self._ss_sources():
                g.add_edge(src, self._monitor, f=self._m2s_f[src], kind="m2s")
        return g

    # -- classification and verdicts (Definition 2, Theorems 2 and 4) ----------------------------------

    def classify(self) -> dict[str, NodeClass]:
        """Class of every node relative to D_M (Definition 2), plus "covered" and "monitor"."""
        if self._classes is None:
            g = self._graph
            up = nx.ancestors(g, self._covered)
            down = nx.descendants(g, self._covered)
            classes: dict[str, NodeClass] = {}
            for n in self._intrinsic:
                if n == self._covered:
                    classes[n] = "covered"
                elif n == self._monitor:
                    classes[n] = "monitor"
                elif n in up:
                    classes[n] = "upstream"
                elif n in down:
                    classes[n] = "downstream"
                else:
                    classes[n] = "independent"
            self._classes = classes
        return dict(self._classes)

    def _pair_to_sink(self) -> list[str]:
        """Path D_M ⇝ sink without D_M (empty when D_M is the sink)."""
        return nx.shortest_path(self._graph, self._covered, self._sink)[1:]

    def verdicts(self) -> dict[str, M2SVerdict]:
        """The verdict on each proposed M2S source, in the order of ``m2s``."""
        if self._verdicts is not None:
            return dict(self._verdicts)
        classes = self.classify()
        g, cov, mon, sink = self._graph, self._covered, self._monitor, self._sink
        out: dict[str, M2SVerdict] = {}
        for src in self._m2s:
            cls_ = classes[src]
            f = self._m2s_f[src]
            shared_all = nx.ancestors(g, src) & nx.ancestors(g, cov)
            common = sorted(shared_all - self._fault_free)
            if cls_ == "independent" and common:
                # Theorem 4's argument applied to the shared input E: E ⇝ D_M and E ⇝ src → D_S, so
                # P(sink=1 | D_M=1, E=1) > 0 under SS where PS guarantees 0.
                e = min(common, key=lambda n: (len(nx.shortest_path(g, n, src)), n))
                to_src = nx.shortest_path(g, e, src)
                witness = (*to_src, mon, *self._pair_to_sink())
                out[src] = M2SVerdict(
                    src, cls_, "inadmissible", "inadmissible", "Theorem 4 (common upstream cause)",
                    f"independent of {cov!r} by Definition 2, but it shares the upstream input(s) {common} with "
                    f"{cov!r}: a fault in {e!r} can corrupt both {cov!r} and {mon!r} "
                    f"({_format_path(witness)}), so P({sink}=1 | {cov}=1, {e}=1) > 0 whereas Perception Simplex "
                    f"guarantees 0. List {e!r} under assumed_fault_free if it is a sensor covered by the "
                    f"'No Sensor Failure' assumption.",
                    witness, f,
                )
            elif cls_ == "independent":
                shared = sorted(shared_all)
                note = ""
                if shared:
                    note = (
                        f" It shares the input(s) {shared} with {cov!r}, assumed fault-free "
                        f"(assumed_fault_free; paper 'No Sensor Failure')."
                    )
                out[src] = M2SVerdict(
                    src, cls_, "admissible", "admissible", "Theorem 2",
                    f"independent of {cov!r} (no directed path either way): using it keeps "
                    f"P({sink}=1 | {src}=0, {cov}=1) = 0 as in Perception Simplex.{note}",
                    (), f,
                )
            elif cls_ == "upstream":
                up_path = nx.shortest_path(g, src, cov)
                witness = (src, mon, *self._pair_to_sink())
                out[src] = M2SVerdict(
                    src, cls_, "inadmissible", "inadmissible", "Theorem 4",
                    f"upstream of {cov!r} ({_format_path(up_path)}): a fault in {src!r} can corrupt both "
                    f"{cov!r} and {mon!r} and reach {sink!r} along {_format_path(witness)}, so "
                    f"P({sink}=1 | {cov}=1, {src}=1) > 0 whereas Perception Simplex guarantees 0.",
                    witness, f,
                )
            elif cls_ == "downstream":
                down_path = nx.shortest_path(g, cov, src)
                cycle = (src, mon, *down_path[1:])
                out[src] = M2SVerdict(
                    src, cls_, "inadmissible", "rejected", "Assumption 6 (§Downstream Functions)",
                    f"downstream of {cov!r} ({_format_path(down_path)}): the edge {src} -> {mon} would close "
                    f"the cycle {_format_path(cycle)} through the Simplex pair; outside the acyclic "
                    f"single-cycle model, rejected.",
                    cycle, f,
                )
            else:  # the covered node itself
                witness = (src, mon, *self._pair_to_sink())
                out[src] = M2SVerdict(
                    src, cls_, "inadmissible", "inadmissible", "Simplex pair (common mode)",
                    f"{src!r} is the covered node: its faults would reach its own monitor, so the pair "
                    f"fails with it ({_format_path(witness)}) and P({sink}=1 | only {cov}=1) > 0.",
                    witness, f,
                )
        self._verdicts = out
        return dict(out)

    def _ss_sources(self) -> tuple[str, ...]:
        """M2S sources whose edges enter the SS propagation graph (rejected ones would close a cycle)."""
        verdicts = self.verdicts()
        return tuple(s for s in self._m2s if verdicts[s].status != "rejected")

    def warnings(self) -> tuple[str, ...]:
        """Structural remarks that are not errors (monitor inputs shared with D_M, excluded edges)."""
        out: list[str] = []
        up = nx.ancestors(self._graph, self._covered)
        for parent in sorted(self._graph.predecessors(self._monitor)):
            if parent in up:
                out.append(
                    f"monitor input {parent!r} ({parent} -> {self._monitor}) is upstream of the covered node "
                    f"{self._covered!r}: the Simplex guarantee assumes it fault-free (Assumptions 7-8); a fault "
                    f"there can reach both."
                )
        for s, v in self.verdicts().items():
            if v.status == "rejected":
                out.append(f"M2S source {s!r} is rejected (downstream); its edge is left out of the SS risk.")
        return tuple(out)

    # -- risk -------------------------------------------------------------------------------------

    def check_evidence(self, evidence: Mapping[str, Any] | None) -> dict[str, int]:
        """Validate evidence ``{node: 0|1}`` (booleans accepted); returns a clean copy."""
        if evidence is None:
            return {}
        if not isinstance(evidence, Mapping):
            raise GraphError(f"evidence must be a mapping node -> 0|1, got {evidence!r}")
        out: dict[str, int] = {}
        for node, value in evidence.items():
            if not isinstance(node, str) or node not in self._intrinsic:
                raise GraphError(f"evidence names unknown node {node!r} (nodes: {', '.join(self._intrinsic)})")
            if isinstance(value, (bool, np.bool_)):
                out[node] = int(bool(value))
            elif isinstance(value, (int, np.integer)) and int(value) in (0, 1):
                out[node] = int(value)
            else:
                raise GraphError(f"evidence[{node!r}] must be 0 or 1, got {value!r}")
        return out

    def _compile(self, architecture: Architecture, evidence: Mapping[str, int]) -> _Circuit:
        """Constant-fold the propagation model and keep only the events that can change the sink."""
        if architecture not in ARCHITECTURES:
            raise GraphError(f"architecture must be one of {ARCHITECTURES}, got {architecture!r}")
        cov, mon = self._covered, self._monitor
        paired = architecture != "ml"
        # computation keys: ("val", v) = X_v; ("out", D_M) = X_{D_M} AND X_{D_S} (the pair's output)
        comp = nx.DiGraph()
        in_edges: dict[tuple[str, str], list[tuple[tuple[str, str], float, str]]] = {}

        def out_key(u: str) -> tuple[str, str]:
            return ("out", u) if (paired and u == cov) else ("val", u)

        prop_edges = [e for e in self._edges if paired or e.target != mon]
        if architecture == "ss":
            prop_edges = prop_edges + [Edge(s, mon, self._m2s_f[s]) for s in self._ss_sources()]
        for n in self._intrinsic:
            if architecture == "ml" and n == mon:
                continue
            comp.add_node(("val", n))
            in_edges[("val", n)] = []
        if paired:
            comp.add_edge(("val", cov), ("out", cov))
            comp.add_edge(("val", mon), ("out", cov))
        for e in prop_edges:
            tgt = ("val", e.target)
            if e.target in evidence:
                continue  # intervention: the parents no longer matter
            # the monitor reads D_M's own fault (an M2S proposal of D_M), never the pair's output
            src = ("val", e.source) if e.target == mon else out_key(e.source)
            comp.add_edge(src, tgt)
            in_edges[tgt].append((src, e.f, f"edge:{e.source}->{e.target}"))
        sink_key = out_key(self._sink)
        relevant = nx.ancestors(comp, sink_key) | {sink_key}
        order = [k for k in nx.topological_sort(comp) if k in relevant]

        # forward pass: status 0 / 1 / "r" (random) with symbolic terms
        status: dict[tuple[str, str], Any] = {}
        terms: dict[tuple[str, str], list[tuple[tuple[str, str] | None, float, str]]] = {}
        for key in order:
            kind, n = key
            if kind == "out":
                a, b = status[("val", cov)], status[("val", mon)]
                status[key] = 0 if (a == 0 or b == 0) else (1 if (a == 1 and b == 1) else "r")
                continue
            if n in evidence:
                status[key] = evidence[n]
                continue
            ts: list[tuple[tuple[str, str] | None, float, str]] = []
            const_one = False
            p = self._intrinsic[n]
            if p == 1.0:
                const_one = True
            elif p > 0.0:
                ts.append((None, p, f"intrinsic:{n}"))
            for parent, f, label in in_edges[key]:
                ps = status[parent]
                if ps == 0 or f == 0.0:
                    continue
                if ps == 1 and f == 1.0:
                    const_one = True
                    break
                ts.append((None if ps == 1 else parent, f if f < 1.0 else 1.0, label))
            if const_one:
                status[key] = 1
            elif not ts:
                status[key] = 0
            else:
                status[key] = "r"
                terms[key] = ts

        if status[sink_key] != "r":
            return _Circuit(np.zeros(0), (), (), -1, bool(status[sink_key]))

        # backward pass: keep only random keys the sink depends on
        live: set[tuple[str, str]] = set()
        stack = [sink_key]
        while stack:
            key = stack.pop()
            if key in live or status[key] != "r":
                continue
            live.add(key)
            if key[0] == "out":
                stack.extend([("val", cov), ("val", mon)])
            else:
                stack.extend(parent for parent, _f, _l in terms[key] if parent is not None)

        slot: dict[tuple[str, str], int] = {}
        ops: list[tuple[str, tuple[Any, ...]]] = []
        probs: list[float] = []
        labels: list[str] = []
        for key in order:
            if key not in live:
                continue
            if key[0] == "out":
                operands = [slot[k] for k in (("val", cov), ("val", mon)) if status[k] == "r"]
                # a constant-1 operand drops out of the AND (constant 0 made the output constant)
                ops.append(("and", tuple(operands)) if len(operands) == 2 else ("or", ((operands[0], -1),)))
            else:
                compiled: list[tuple[int, int]] = []
                for parent, f, label in terms[key]:
                    event = -1
                    if f < 1.0 or parent is None:
                        event = len(probs)
                        probs.append(f)
                        labels.append(label)
                    compiled.append((slot[parent] if parent is not None else -1, event))
                ops.append(("or", tuple(compiled)))
            slot[key] = len(ops) - 1
        return _reduce(_Circuit(np.asarray(probs, dtype=float), tuple(labels), tuple(ops), slot[sink_key], None))

    def n_events(self, evidence: Mapping[str, Any] | None = None, architecture: Architecture = "ss") -> int:
        """Number of random events exact inference would enumerate (2^n assignments)."""
        return self._compile(architecture, self.check_evidence(evidence)).n_events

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
        """P(sink faulty | do(evidence)) under ``architecture`` (DESIGN.md "Core", paper Theorems 2–4).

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
        ev = self.check_evidence(evidence)
        if method not in ("auto", "exact", "mc"):
            raise GraphError(f"method must be 'auto', 'exact' or 'mc', got {method!r}")
        circuit = self._compile(architecture, ev)
        k = circuit.n_events
        if circuit.sink_const is not None or circuit.sink_prob is not None:
            # no random event left (constant, or collapsed exactly by the reduction)
            p = float(circuit.sink_const) if circuit.sink_const is not None else float(circuit.sink_prob)  # type: ignore[arg-type]
            return RiskEstimate(architecture, p, "exact", p, p, 1.0, None, 0)
        if method != "mc":
            limit = max_exact_events if method == "exact" else min(max_exact_events, AUTO_EXACT_EVENT_LIMIT)
            try:
                p = _exact(circuit, limit)
            except _BudgetExceeded:
                if method == "exact":
                    raise GraphError(
                        f"exact inference over {k} random events needs more than 2^{limit} assignment "
                        f"evaluations; use method='mc' (CLI: --samples N)"
                    ) from None
            else:
                return RiskEstimate(architecture, p, "exact", p, p, 1.0, None, k)
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
            raise GraphError(f"samples must be a positive integer, got {samples!r}")
        if not (isinstance(confidence, float) and 0.0 < confidence < 1.0):
            raise GraphError(f"confidence must be a float in (0, 1), got {confidence!r}")
        hits = _monte_carlo(circuit, int(samples), np.random.default_rng(seed))
        lo, hi = _wilson(hits, int(samples), confidence)
        return RiskEstimate(architecture, hits / int(samples), "monte-carlo", lo, hi, confidence, int(samples), k)

    def risks(self, evidence: Mapping[str, Any] | None = None, **kwargs: Any) -> dict[str, RiskEstimate]:
        """:meth:`risk` for ``ml``, ``ps`` and ``ss`` (same keyword arguments)."""
        return {a: self.risk(evidence, a, **kwargs) for a in ARCHITECTURES}

    def check(self, evidence: Mapping[str, Any] | None = None, **kwargs: Any) -> GraphReport:
        """Classes, verdicts, the three risk figures and warnings in one report."""
        ev = self.check_evidence(evidence)
        return GraphReport(
            name=self.name,
            sink=self._sink,
            covered=self._covered,
            monitor=self._monitor,
            classes=self.classify(),
            verdicts=self.verdicts(),
            risk=self.risks(ev, **kwargs),
            evidence=ev,
            warnings=self.warnings(),
        )

    # -- drawing ----------------------------------------------------------------------------------

    def plot(self, path: str | os.PathLike[str], report: GraphReport | None = None) -> Path:
        """Draw the DAG coloured by class, the Simplex pair boxed, M2S edges dashed (green =
        admissible, red = inadmissible); writes a PNG (matplotlib, Agg backend)."""
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib import pyplot as plt
        from matplotlib.lines import Line2D
        from matplotlib.patches import FancyBboxPatch, Patch

        report = report or self.check()
        classes = report.classes
        colours = {
            "independent": "#4caf50", "upstream": "#ff9800", "downstream": "#90a4ae",
            "covered": "#e53935", "monitor": "#8e24aa",
        }
        g = self._graph
        layer: dict[str, int] = {}
        for depth, generation in enumerate(nx.topological_generations(g.subgraph(n for n in g if n != self._monitor))):
            for n in generation:
                layer[n] = depth
        layer[self._monitor] = layer[self._covered]
        columns: dict[int, list[str]] = {}
        for n in self._intrinsic:
            if n != self._monitor:
                columns.setdefault(layer[n], []).append(n)
        pos: dict[str, tuple[float, float]] = {}
        for x, members in columns.items():
            members.sort(key=lambda n: (n != self._covered, n))
            for i, n in enumerate(members):
                pos[n] = (float(x), -1.6 * i)
        cx, cy = pos[self._covered]
        # the monitor sits right below the covered node; move the others in that column down
        for n in columns[layer[self._covered]]:
            if n != self._covered:
                pos[n] = (pos[n][0], pos[n][1] - 1.6)
        pos[self._monitor] = (cx, cy - 1.2)

        n_cols = max(columns) + 1
        node_size = 1900
        fig, ax = plt.subplots(figsize=(max(6.0, 2.2 * n_cols), 5.5))
        pair = FancyBboxPatch((cx - 0.35, cy - 1.65), 0.7, 2.1, boxstyle="round,pad=0.08",
                              fill=False, linestyle="--", edgecolor="#555555", linewidth=1.2)
        ax.add_patch(pair)
        ax.text(cx, cy + 0.62, "Simplex pair", ha="center", va="bottom", fontsize=8, color="#555555")
        # edges skipping a layer are curved so that they do not hide behind collinear ones
        for long_edges, rad in ((False, 0.0), (True, 0.2)):
            chosen = [e for e in self._edges if (abs(layer[e.target] - layer[e.source]) > 1) == long_edges]
            if not chosen:
                continue
            style = f"arc3,rad={rad}"
            nx.draw_networkx_edges(g, pos, edgelist=[(e.source, e.target) for e in chosen], ax=ax,
                                   edge_color="#616161", arrows=True, arrowsize=14, node_size=node_size,
                                   connectionstyle=style)
            nx.draw_networkx_edge_labels(g, pos, edge_labels={(e.source, e.target): f"{e.f:g}" for e in chosen},
                                         ax=ax, font_size=7, connectionstyle=style)
        verdicts = report.verdicts
        m2s_graph = nx.DiGraph()
        m2s_graph.add_nodes_from(pos)
        for s in self._m2s:
            m2s_graph.add_edge(s, self._monitor)
        for s in self._m2s:
            colour = "#2e7d32" if verdicts[s].admissible else "#c62828"
            nx.draw_networkx_edges(m2s_graph, pos, edgelist=[(s, self._monitor)], ax=ax, edge_color=colour,
                                   style="dashed", arrows=True, arrowsize=14, node_size=node_size,
                                   connectionstyle="arc3,rad=0.25")
            nx.draw_networkx_edge_labels(m2s_graph, pos, edge_labels={(s, self._monitor): f"M2S {self._m2s_f[s]:g}"},
                                         ax=ax, font_size=7, font_color=colour, connectionstyle="arc3,rad=0.25")
        nx.draw_networkx_nodes(g, pos, ax=ax, node_size=node_size,
                               node_color=[colours[classes[n]] for n in g.nodes], edgecolors="black")
        nx.draw_networkx_labels(g, pos, ax=ax, font_size=7)
        handles = [Patch(color=c, label=k) for k, c in colours.items()]
        handles += [Line2D([0], [0], color="#2e7d32", linestyle="--", label="M2S admissible"),
                    Line2D([0], [0], color="#c62828", linestyle="--", label="M2S inadmissible")]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
        risk = report.risk
        ev = ", ".join(f"{k}={v}" for k, v in report.evidence.items()) or "none"
        ax.set_title(
            f"{self.name or 'autonomy graph'} — P({self._sink} faulty | {ev}): "
            f"ML {risk['ml'].p:.4g}, PS {risk['ps'].p:.4g}, SS {risk['ss'].p:.4g}",
            fontsize=9,
        )
        ax.axis("off")
        ax.margins(0.15)
        fig.tight_layout()
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(target, dpi=120)
        plt.close(fig)
        return target


# ----------------------------------------------------------------------------------------------
# inference kernels (pure functions of the compiled circuit)
# ----------------------------------------------------------------------------------------------


def _enumerate(circuit: _Circuit) -> float:
    """Exact P(sink) by enumerating the 2^k event assignments in numpy blocks of 2^20.

    The low ``L = min(k, 20)`` events vary inside a block (bit arrays and weights computed once),
    the high ``k - L`` events are scalars per block.
    """
    probs = circuit.probs
    k = probs.size
    n_low = min(k, _BLOCK_BITS)
    idx = np.arange(1 << n_low, dtype=np.int64)
    low_bits = [((idx >> j) & 1).astype(bool) for j in range(n_low)]
    w_low = np.ones(1)
    for j in range(n_low):  # w[i] = prod_j (p_j if bit j of i else 1 - p_j)
        w_low = np.concatenate([w_low * (1.0 - probs[j]), w_low * probs[j]])
    total = 0.0
    n_high = k - n_low
    for block in range(1 << n_high):
        w_high = 1.0
        high_bits = []
        for j in range(n_high):
            bit = bool((block >> j) & 1)
            p = probs[n_low + j]
            w_high *= p if bit else (1.0 - p)
            high_bits.append(np.bool_(bit))
        if w_high == 0.0:
            continue
        sink = circuit.evaluate(low_bits + high_bits)
        if isinstance(sink, np.ndarray):
            total += w_high * float(w_low[sink].sum())
        elif sink:
            total += w_high * float(w_low.sum())
    return min(1.0, max(0.0, total))


def _monte_carlo(circuit: _Circuit, samples: int, rng: np.random.Generator) -> int:
    """Number of samples (of ``samples``) in which the sink is faulty; batches of ≈ 4 M draws."""
    probs = circuit.probs[:, None]
    k = circuit.probs.size
    batch = int(max(1024, min(1 << 18, (1 << 22) // max(k, 1))))
    hits = 0
    done = 0
    while done < samples:
        n = min(batch, samples - done)
        draws = rng.random((k, n)) < probs
        sink = circuit.evaluate(list(draws))
        hits += int(np.count_nonzero(sink))
        done += n
    return hits
