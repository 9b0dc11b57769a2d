"""The graph file's schema: names, probabilities, nodes, edges, the Simplex pair, M2S proposals,
``assumed_fault_free``, YAML/JSON reading with duplicate-key detection (docs/faultgraph.md
"Schema"; docs/design.md "Contracts / Graph YAML"). Everything returns clean values or raises
:class:`GraphError` naming the offending item.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx

from synsimplex.core.faultgraph.values import Edge, GraphError
from synsimplex.safe_load import load_json, load_yaml, read_text
from synsimplex.validation import check_probability

TOP_LEVEL_KEYS = ("nodes", "edges", "simplex", "m2s", "m2s_f", "assumed_fault_free", "name", "description")
_EDGE_KEYS = ("from", "to", "f")


@dataclass(frozen=True)
class GraphStructure:
    """A validated graph: what every analysis (admissibility, risk, plot) reads.

    Attributes:
        name: a label for reports.
        intrinsic: node → intrinsic fault probability p (file order).
        edges: the depend edges of the file (without the proposed M2S edges).
        dag: the file graph as a networkx DiGraph (edge attribute ``f``); treat as read-only.
        covered, monitor: the Simplex pair D_M, D_S.
        sink: the unique downstream node (Assumption 5).
        m2s: the proposed M2S sources, in file order; m2s_f their edge probabilities.
        fault_free: the inputs declared ``assumed_fault_free``.
    """

    name: str
    intrinsic: dict[str, float]
    edges: tuple[Edge, ...]
    dag: nx.DiGraph
    covered: str
    monitor: str
    sink: str
    m2s: tuple[str, ...]
    m2s_f: dict[str, float]
    fault_free: frozenset[str]


def check_prob(where: str, value: Any) -> float:
    """A probability in [0, 1] (booleans and strings refused), as :class:`GraphError`."""
    return check_probability(where, value, error=GraphError)


def check_name(where: str, value: Any) -> str:
    if not isinstance(value, str):
        hint = ""
        if isinstance(value, (bool, int, float)) or value is None:
            hint = " (YAML reads unquoted yes/no/on/off/true/false/null as booleans or null and digits as numbers: quote the name)"
        raise GraphError(f"{where} must be a node name (a string), got {value!r}{hint}")
    if not value.strip():
        raise GraphError(f"{where} must be a non-empty node name, got {value!r}")
    return value


def format_path(path: Sequence[str]) -> str:
    return " -> ".join(path)


# ----------------------------------------------------------------------------------------------


def parse_structure(
    nodes: Any, edges: Any, covered: Any, monitor: Any, m2s: Any, m2s_f: Any, fault_free: Any, name: str
) -> GraphStructure:
    """Validate every part of a graph and return it as one :class:`GraphStructure`."""
    intrinsic = parse_nodes(nodes)
    parsed_edges = parse_edges(edges, intrinsic)
    cov = check_name("simplex.covered", covered)
    mon = check_name("simplex.monitor", monitor)
    for role, node in (("covered", cov), ("monitor", mon)):
        if node not in intrinsic:
            raise GraphError(f"simplex.{role}: unknown node {node!r} (not in nodes)")
    if cov == mon:
        raise GraphError(f"simplex: covered and monitor must be different nodes, both are {cov!r}")
    dag = nx.DiGraph()
    dag.add_nodes_from(intrinsic)
    for e in parsed_edges:
        dag.add_edge(e.source, e.target, f=e.f)
    sink = check_structure(dag, cov, mon)
    sources, probs = parse_m2s(m2s, m2s_f, dag, mon)
    free = parse_fault_free(fault_free, intrinsic, cov, mon)
    return GraphStructure(str(name), intrinsic, parsed_edges, dag, cov, mon, sink, sources, probs, free)


def parse_nodes(nodes: Any) -> dict[str, float]:
    """``nodes``: names, ``{name: p}`` entries, ``(name, p)`` tuples or a mapping name → p."""
    out: dict[str, float] = {}

    def add(where: str, name: Any, p: Any) -> None:
        node = check_name(where, name)
        if node in out:
            raise GraphError(f"{where}: duplicate node name {node!r}")
        out[node] = 0.0 if p is None else check_prob(f"{where} ({node}) intrinsic fault probability", p)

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

def parse_edges(edges: Any, intrinsic: Mapping[str, float]) -> tuple[Edge, ...]:
    """``edges``: :class:`Edge`, ``(source, target[, f])`` tuples or ``{from, to, f}`` mappings."""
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
        src = check_name(f"{where}.from", src)
        dst = check_name(f"{where}.to", dst)
        label = f"{where} ({src} -> {dst})"
        for node in (src, dst):
            if node not in intrinsic:
                raise GraphError(f"{label}: unknown node {node!r} (not in nodes)")
        if src == dst:
            raise GraphError(f"{label}: self-loop on {src!r} (the dependency graph must be acyclic, Assumption 6)")
        fv = check_prob(f"{label}.f", f)
        if (src, dst) in seen:
            raise GraphError(f"{label}: duplicate edge (already edges[{seen[(src, dst)]}])")
        seen[(src, dst)] = i
        out.append(Edge(src, dst, fv))
    return tuple(out)

def check_structure(g: nx.DiGraph, cov: str, mon: str) -> str:
    """DAG (Assumption 6), a monitor without outgoing edges and inputs not below D_M, a unique sink
    (Assumption 5); returns the sink."""
    try:
        cycle = nx.find_cycle(g)
    except nx.NetworkXNoCycle:
        cycle = None
    if cycle:
        path = [u for u, _v in cycle] + [cycle[0][0]]
        raise GraphError(f"the graph has a cycle: {format_path(path)} (the dependency graph must be acyclic, Assumption 6)")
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
    return sinks[0]

def parse_fault_free(names: Any, intrinsic: Mapping[str, float], cov: str, mon: str) -> frozenset[str]:
    """``assumed_fault_free``: known nodes without intrinsic fault, outside the Simplex pair."""
    if names is None:
        return frozenset()
    if isinstance(names, (str, bytes)) or not isinstance(names, Iterable):
        raise GraphError(f"assumed_fault_free must be a list of node names, got {names!r}")
    out = set()
    for item in names:
        n = check_name("assumed_fault_free item", item)
        if n not in intrinsic:
            raise GraphError(f"assumed_fault_free: unknown node {n!r} (not in nodes)")
        if intrinsic[n] > 0:
            raise GraphError(
                f"assumed_fault_free: node {n!r} has an intrinsic fault probability {intrinsic[n]!r} > 0"
            )
        if n in (cov, mon):
            raise GraphError(f"assumed_fault_free: {n!r} is part of the Simplex pair")
        out.add(n)
    return frozenset(out)

def parse_m2s(m2s: Any, m2s_f: Any, g: nx.DiGraph, mon: str) -> tuple[tuple[str, ...], dict[str, float]]:
    """``m2s`` sources (known, not the monitor, no duplicate, not already a monitor input) and their
    ``m2s_f`` (default 1.0); returns (sources in order, source → f)."""
    if m2s is None:
        m2s = ()
    if isinstance(m2s, (str, bytes, Mapping)) or not isinstance(m2s, Iterable):
        raise GraphError(f"m2s must be a list of node names, got {m2s!r}")
    sources: list[str] = []
    for i, item in enumerate(m2s):
        where = f"m2s[{i}]"
        src = check_name(where, item)
        if src not in g:
            raise GraphError(f"{where}: unknown node {src!r} (not in nodes)")
        if src == mon:
            raise GraphError(f"{where}: {src!r} is the monitor itself (an M2S edge {src} -> {src} is a self-loop)")
        if src in sources:
            raise GraphError(f"{where}: duplicate M2S source {src!r}")
        if g.has_edge(src, mon):
            raise GraphError(
                f"{where}: {src!r} already feeds the monitor through edges ({src} -> {mon}); "
                f"an M2S proposal adds that edge, so list it in one place only"
            )
        sources.append(src)
    probs = {s: 1.0 for s in sources}
    if m2s_f is not None:
        if not isinstance(m2s_f, Mapping):
            raise GraphError(f"m2s_f must be a mapping source -> f, got {m2s_f!r}")
        for key, f in m2s_f.items():
            src = check_name(f"m2s_f key {key!r}", key)
            if src not in probs:
                raise GraphError(f"m2s_f[{src!r}]: {src!r} is not a proposed M2S source (m2s = {sources})")
            probs[src] = check_prob(f"m2s_f[{src!r}]", f)
    return tuple(sources), probs


def graph_arguments(data: Any, *, name: str = "") -> dict[str, Any]:
    """The keyword arguments of ``AutonomyGraph`` from the parsed file (docs/design.md "Contracts /
    Graph YAML"): top-level and ``simplex`` keys checked, optional keys defaulted."""
    if not isinstance(data, Mapping):
        raise GraphError(f"the graph must be a mapping with keys nodes, edges, simplex, m2s, got {type(data).__name__}")
    unknown = [k for k in data if k not in TOP_LEVEL_KEYS]
    if unknown:
        raise GraphError(f"unknown top-level key(s) {unknown} (expected {', '.join(TOP_LEVEL_KEYS)})")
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
    return {
        "nodes": data["nodes"],
        "edges": data.get("edges") or [],
        "covered": simplex["covered"],
        "monitor": simplex["monitor"],
        "m2s": data.get("m2s") or [],
        "m2s_f": data.get("m2s_f"),
        "assumed_fault_free": data.get("assumed_fault_free") or (),
        "name": str(label) if label is not None else "",
    }


def parse_yaml_text(text: str) -> Any:
    """YAML text → Python data through :func:`synsimplex.safe_load.load_yaml` (duplicate keys,
    anchors/aliases, nesting, over-long integers, NUL and syntax errors are one-line
    :class:`GraphError` with line and column)."""
    data = load_yaml(text, error=GraphError)
    if data is None:
        raise GraphError("the graph file is empty")
    return data


def parse_json_text(text: str) -> Any:
    """JSON text → Python data through :func:`synsimplex.safe_load.load_json` (duplicate keys,
    nesting, over-long integers and syntax errors are one-line :class:`GraphError`)."""
    return load_json(text, error=GraphError)


def read_graph_file(p: Path) -> str:
    """The file's text, or a :class:`GraphError` saying why it cannot be read."""
    if not p.exists():
        raise GraphError(f"graph file not found: {p}")
    if not p.is_file():
        raise GraphError(f"graph path is not a file: {p}")
    return read_text(p, "graph file", error=GraphError)  # size and UTF-8 checked before the parse
