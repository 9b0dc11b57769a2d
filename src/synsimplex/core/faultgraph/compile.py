"""Compile one architecture's propagation model into a :class:`_Circuit` over the independent
random events (intrinsic faults, edge propagations), constant-folding p, f ∈ {0, 1} and evidence
and keeping only the events that can change the sink (docs/faultgraph.md "How the risk is
computed", step 1; the model of docs/design.md "Contracts / Graph YAML").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import networkx as nx
import numpy as np

from synsimplex.core.faultgraph.circuit import Op, Term, _Circuit, _reduce
from synsimplex.core.faultgraph.schema import GraphStructure
from synsimplex.core.faultgraph.values import ARCHITECTURES, Architecture, Edge, GraphError

Key = tuple[str, str]  # ("val", v) = X_v; ("out", D_M) = X_{D_M} AND X_{D_S}, the pair's output


class _InEdge(NamedTuple):
    """A propagation into a computation key: from ``parent`` with probability ``f``, event ``label``."""

    parent: Key
    f: float
    label: str


class _SymTerm(NamedTuple):
    """A symbolic OR term of a random key: ``parent`` (``None`` = constant 1) AND an event (q, label)."""

    parent: Key | None
    q: float
    label: str


class _Model(NamedTuple):
    """One architecture's computation graph: keys in topological order (only those the sink
    depends on), the propagations into each key, and the sink's key."""

    order: list[Key]
    in_edges: dict[Key, list[_InEdge]]
    sink_key: Key


def compile_circuit(
    s: GraphStructure,
    architecture: Architecture,
    evidence: Mapping[str, int],
    ss_sources: Sequence[str],
    *,
    reduce: bool = True,
) -> _Circuit:
    """Constant-fold the propagation model and keep only the events that can change the sink.

    ``ss_sources`` are the M2S sources whose edges enter the SS model (rejected ones would close
    a cycle). With ``reduce=False`` every event is a raw one, labelled ``intrinsic:v`` or
    ``edge:u->v`` (what common random numbers key on); else the series/parallel reduction runs.
    """
    if architecture not in ARCHITECTURES:
        raise GraphError(f"architecture must be one of {ARCHITECTURES}, got {architecture!r}")
    model = _model(s, architecture, evidence, ss_sources)
    status, terms = _fold(s, model, evidence)
    if status[model.sink_key] != "r":
        return _Circuit(np.zeros(0), (), (), -1, bool(status[model.sink_key]))
    live = _live_keys(s, model.sink_key, status, terms)
    circuit = _emit(s, model, status, terms, live)
    return _reduce(circuit) if reduce else circuit


def _model(s: GraphStructure, architecture: Architecture, evidence: Mapping[str, int], ss_sources: Sequence[str]) -> _Model:
    cov, mon = s.covered, s.monitor
    paired = architecture != "ml"
    comp = nx.DiGraph()
    in_edges: dict[Key, list[_InEdge]] = {}

    def out_key(u: str) -> Key:
        return ("out", u) if (paired and u == cov) else ("val", u)

    prop_edges = [e for e in s.edges if paired or e.target != mon]
    if architecture == "ss":
        prop_edges = prop_edges + [Edge(src, mon, s.m2s_f[src]) for src in ss_sources]
    for n in s.intrinsic:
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
        in_edges[tgt].append(_InEdge(src, e.f, f"edge:{e.source}->{e.target}"))
    sink_key = out_key(s.sink)
    relevant = nx.ancestors(comp, sink_key) | {sink_key}
    return _Model([k for k in nx.topological_sort(comp) if k in relevant], in_edges, sink_key)


def _fold(s: GraphStructure, model: _Model, evidence: Mapping[str, int]) -> tuple[dict[Key, Any], dict[Key, list[_SymTerm]]]:
    """Forward pass: each key's status 0 / 1 / "r" (random), with the symbolic terms of random keys."""
    status: dict[Key, Any] = {}
    terms: dict[Key, list[_SymTerm]] = {}
    for key in model.order:
        kind, n = key
        if kind == "out":
            a, b = status[("val", s.covered)], status[("val", s.monitor)]
            status[key] = 0 if (a == 0 or b == 0) else (1 if (a == 1 and b == 1) else "r")
            continue
        if n in evidence:
            status[key] = evidence[n]
            continue
        ts: list[_SymTerm] = []
        const_one = False
        p = s.intrinsic[n]
        if p == 1.0:
            const_one = True
        elif p > 0.0:
            ts.append(_SymTerm(None, p, f"intrinsic:{n}"))
        for parent, f, label in model.in_edges[key]:
            ps = status[parent]
            if ps == 0 or f == 0.0:
                continue
            if ps == 1 and f == 1.0:
                const_one = True
                break
            ts.append(_SymTerm(None if ps == 1 else parent, f if f < 1.0 else 1.0, label))
        if const_one:
            status[key] = 1
        elif not ts:
            status[key] = 0
        else:
            status[key] = "r"
            terms[key] = ts
    return status, terms


def _live_keys(s: GraphStructure, sink_key: Key, status: Mapping[Key, Any], terms: Mapping[Key, list[_SymTerm]]) -> set[Key]:
    """Backward pass: the random keys the sink depends on."""
    live: set[Key] = set()
    stack = [sink_key]
    while stack:
        key = stack.pop()
        if key in live or status[key] != "r":
            continue
        live.add(key)
        if key[0] == "out":
            stack.extend([("val", s.covered), ("val", s.monitor)])
        else:
            stack.extend(t.parent for t in terms[key] if t.parent is not None)
    return live


def _emit(
    s: GraphStructure, model: _Model, status: Mapping[Key, Any], terms: Mapping[Key, list[_SymTerm]], live: set[Key]
) -> _Circuit:
    """The live keys as circuit slots, one event per term that is not certain."""
    slot: dict[Key, int] = {}
    ops: list[Op] = []
    probs: list[float] = []
    labels: list[str] = []
    for key in model.order:
        if key not in live:
            continue
        if key[0] == "out":
            operands = [slot[k] for k in (("val", s.covered), ("val", s.monitor)) if status[k] == "r"]
            # a constant-1 operand drops out of the AND (constant 0 made the output constant)
            ops.append(Op("and", tuple(operands)) if len(operands) == 2 else Op("or", (Term(operands[0], -1),)))
        else:
            compiled: list[Term] = []
            for parent, f, label in terms[key]:
                event = -1
                if f < 1.0 or parent is None:
                    event = len(probs)
                    probs.append(f)
                    labels.append(label)
                compiled.append(Term(slot[parent] if parent is not None else -1, event))
            ops.append(Op("or", tuple(compiled)))
        slot[key] = len(ops) - 1
    return _Circuit(np.asarray(probs, dtype=float), tuple(labels), tuple(ops), slot[model.sink_key], None)
