"""Fault-graph semantics: the paper's closed forms (Fig. 3a/3b, Theorems 2–4), classification
against networkx reachability on random DAGs, exact inference against an independent brute-force
enumeration, and Monte Carlo against exact."""

from __future__ import annotations

import itertools
import math
from unittest import mock

import hypothesis.strategies as st
import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from synsimplex.core import faultgraph
from synsimplex.core.faultgraph import AutonomyGraph, GraphError, _enumerate
from synsimplex.core.faultgraph.compile import compile_circuit

prob = st.floats(0.0, 1.0, allow_nan=False)
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def fig3a(f1: float, f2: float, f3: float) -> AutonomyGraph:
    return AutonomyGraph(["B", "D_M", "D_S", "A"], [("B", "A", f1), ("D_M", "A", f2)], "D_M", "D_S", ["B"], {"B": f3})


def fig3b(f1: float, f2: float, f3: float) -> AutonomyGraph:
    return AutonomyGraph(["E", "D_M", "D_S", "A"], [("E", "D_M", f2), ("D_M", "A", f1)], "D_M", "D_S", ["E"], {"E": f3})


def p(graph: AutonomyGraph, evidence, arch) -> float:
    return graph.risk(evidence, arch, method="exact").p


# ---------------------------------------------------------------------------------------------
# closed forms of the paper
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(prob, prob, prob)
def test_fig3a_independent_closed_forms_and_theorem3_ordering(f1, f2, f3):
    g = fig3a(f1, f2, f3)
    assert g.classify()["B"] == "independent" and g.verdicts()["B"].verdict == "admissible"
    both = {"B": 1, "D_M": 1}
    ml, ps, ss = (p(g, both, a) for a in ("ml", "ps", "ss"))
    assert ml == pytest.approx(f1 + f2 - f1 * f2, abs=1e-12)
    assert ps == pytest.approx(f1, abs=1e-12)
    assert ss == pytest.approx(f1 + f2 * f3 - f1 * f2 * f3, abs=1e-12)
    assert ps <= ss + 1e-12 and ss <= ml + 1e-12  # Comparative Risk Bounds (paper Theorem 3)
    # only D_M faulty: the guarantee of PS, kept by SS (paper Theorem 2)
    only_dm = {"B": 0, "D_M": 1}
    assert p(g, only_dm, "ps") == 0.0 and p(g, only_dm, "ss") == 0.0
    assert p(g, only_dm, "ml") == pytest.approx(f2, abs=1e-12)
    only_b = {"B": 1, "D_M": 0}
    for arch in ("ml", "ps", "ss"):
        assert p(g, only_b, arch) == pytest.approx(f1, abs=1e-12)


@SETTINGS
@given(prob, prob, prob)
def test_fig3b_upstream_closed_forms(f1, f2, f3):
    g = fig3b(f1, f2, f3)
    v = g.verdicts()["E"]
    assert g.classify()["E"] == "upstream" and v.verdict == "inadmissible"
    assert v.witness == ("E", "D_S", "A")
    both = {"D_M": 1, "E": 1}
    assert p(g, both, "ml") == pytest.approx(f1, abs=1e-12)
    assert p(g, both, "ps") == 0.0
    assert p(g, both, "ss") == pytest.approx(f1 * f3, abs=1e-12)
    for ev in ({"D_M": 1, "E": 0}, {"D_M": 0, "E": 1}):
        assert p(g, ev, "ps") == 0.0 and p(g, ev, "ss") == 0.0
    # the upstream fault alone, not as evidence on D_M: it reaches D_M with f2 and D_S with f3
    assert p(g, {"E": 1}, "ss") == pytest.approx(f2 * f3 * f1, abs=1e-12)
    assert p(g, {"E": 1}, "ml") == pytest.approx(f2 * f1, abs=1e-12)


def test_downstream_is_rejected_with_the_cycle_and_left_out_of_the_ss_risk():
    g = AutonomyGraph(
        ["B", "D_M", "C", "D_S", "A"],
        [("B", "A", 0.3), ("D_M", "C", 0.8), ("C", "A", 0.6)],
        "D_M", "D_S", ["C"], {"C": 0.5},
    )
    v = g.verdicts()["C"]
    assert (v.node_class, v.verdict, v.status) == ("downstream", "inadmissible", "rejected")
    assert v.witness == ("C", "D_S", "C")
    assert p(g, {"D_M": 1}, "ss") == p(g, {"D_M": 1}, "ps") == 0.0
    assert any("rejected" in w for w in g.warnings())
    assert g.check().exit_code == 1


def test_covered_node_as_m2s_source_is_common_mode():
    g = AutonomyGraph(["D_M", "D_S", "A"], [("D_M", "A", 0.7)], "D_M", "D_S", ["D_M"], {"D_M": 0.4})
    v = g.verdicts()["D_M"]
    assert (v.node_class, v.verdict) == ("covered", "inadmissible")
    assert p(g, {"D_M": 1}, "ps") == 0.0
    assert p(g, {"D_M": 1}, "ss") == pytest.approx(0.7 * 0.4)


def test_evidence_is_an_intervention_and_the_monitor_semantics():
    # E -> D_M with f=1: observing D_M=0 would make E=1 impossible; as an intervention it is not
    g = fig3b(1.0, 1.0, 1.0)
    assert p(g, {"E": 1, "D_M": 0}, "ss") == 0.0
    assert p(g, {"E": 1}, "ss") == 1.0
    # a faulty monitor alone does not make the pair faulty; with D_M it does
    g = fig3a(0.0, 1.0, 0.0)
    assert p(g, {"D_S": 1}, "ps") == 0.0
    assert p(g, {"D_S": 1, "D_M": 1}, "ps") == 1.0
    assert p(g, {"D_S": 1, "D_M": 1}, "ml") == 1.0
    # the monitor's own (file) inputs count in PS too
    g = AutonomyGraph(["L", "D_M", "D_S", "A"], [("L", "D_M", 0.5), ("L", "D_S", 0.25), ("D_M", "A", 1.0)], "D_M", "D_S")
    assert p(g, {"L": 1}, "ps") == pytest.approx(0.5 * 0.25)
    # ... and such an input, upstream of D_M, is inadmissible (issue 10.8): PS itself can fail
    gate = g.monitor_inputs()["L"]
    assert gate.verdict == "inadmissible" and gate.shared == ("L",) and g.check().exit_code == 1


def test_intrinsic_faults_without_evidence():
    g = AutonomyGraph({"B": 0.1, "D_M": 0.2, "D_S": 0.0, "A": 0.05}, [("B", "A", 0.5), ("D_M", "A", 0.5)], "D_M", "D_S")
    q_b, q_dm, q_a = 0.1 * 0.5, 0.2 * 0.5, 0.05
    assert p(g, {}, "ml") == pytest.approx(1 - (1 - q_b) * (1 - q_dm) * (1 - q_a))
    assert p(g, {}, "ps") == pytest.approx(1 - (1 - q_b) * (1 - q_a))
    assert p(g, {"A": 0}, "ml") == 0.0 and p(g, {"A": 1}, "ps") == 1.0


def test_covered_node_as_the_sink():
    g = AutonomyGraph(["S", "D_M", "D_S"], [("S", "D_M", 0.5), ("S", "D_S", 0.5)], "D_M", "D_S")
    assert g.sink == "D_M"
    assert p(g, {"S": 1}, "ml") == pytest.approx(0.5)
    assert p(g, {"S": 1}, "ps") == pytest.approx(0.25)


def test_only_relevant_events_are_enumerated():
    g = fig3a(0.3, 0.6, 0.5)
    ev = {"B": 1, "D_M": 1}
    # trees collapse exactly (series/parallel reduction): nothing left to enumerate
    assert [g.n_events(ev, a) for a in ("ml", "ps", "ss")] == [0, 0, 0]
    assert g.n_events({"B": 0, "D_M": 1}, "ss") == 0  # D_S cannot fault: the pair is constant 0
    # a shared random node (reconvergence) must be enumerated: its event and its two edges
    d = diamond([0.5], [0.3], [0.6])
    assert d.n_events({}, "ml") == 3
    assert d.risk({}, "ml").p == pytest.approx(diamond_closed_form([0.5], [0.3], [0.6]))
    assert d.n_events({"s0": 1}, "ml") == 0


def diamond(ps, fx, fy) -> AutonomyGraph:
    """Sources s_i (intrinsic p_i) each feed X and Y, which both feed the sink A (f = 1): every
    s_i is shared, so the enumeration keeps 3 events per source."""
    n = len(ps)
    nodes = {f"s{i}": ps[i] for i in range(n)} | {"X": 0.0, "Y": 0.0, "D_M": 0.0, "D_S": 0.0, "A": 0.0}
    edges = [(f"s{i}", "X", fx[i]) for i in range(n)] + [(f"s{i}", "Y", fy[i]) for i in range(n)]
    edges += [("X", "A", 1.0), ("Y", "A", 1.0), ("D_M", "A", 1.0)]
    return AutonomyGraph(nodes, edges, "D_M", "D_S")


def diamond_closed_form(ps, fx, fy) -> float:
    return 1.0 - math.prod(1.0 - p_ * (1.0 - (1.0 - a) * (1.0 - b)) for p_, a, b in zip(ps, fx, fy))


def test_factoring_and_enumeration_blocks_match_the_closed_form():
    n = 9  # 27 events: beyond plain enumeration's reach, exact by factoring on the shared sources
    rng = np.random.default_rng(0)
    ps, fx, fy = (list(rng.uniform(0.1, 0.6, n)) for _ in range(3))
    g = diamond(ps, fx, fy)
    exact = diamond_closed_form(ps, fx, fy)
    assert g.n_events({}, "ml") == 3 * n
    r = g.risk({}, "ml")
    assert r.method == "exact" and r.p == pytest.approx(exact, abs=1e-12)
    with pytest.raises(GraphError, match="needs more than 2\\^10 assignment evaluations"):
        g.risk({}, "ml", method="exact", max_exact_events=10)
    # plain enumeration in several 2^20 blocks (no factoring) agrees too
    small = diamond(ps[:7], fx[:7], fy[:7])
    circuit = compile_circuit(small.structure, "ml", {}, ())
    assert circuit.n_events == 21
    assert _enumerate(circuit) == pytest.approx(diamond_closed_form(ps[:7], fx[:7], fy[:7]), abs=1e-12)


def _dense(n: int, seed: int) -> AutonomyGraph:
    """Every node feeds every later node (maximal reconvergence), all random: too hard for exact."""
    rng = np.random.default_rng(seed)
    names = [f"v{i}" for i in range(n)]
    edges = [(names[i], names[j], float(rng.uniform(0.2, 0.8))) for j in range(n) for i in range(j)]
    return AutonomyGraph({m: 0.1 for m in names} | {"mon": 0.0}, edges, names[1], "mon")


def test_auto_switches_to_monte_carlo_when_exact_is_too_expensive():
    g = _dense(20, 0)
    auto = g.risk({}, "ml", samples=20_000)
    assert auto.method == "monte-carlo" and auto.samples == 20_000 and auto.n_events > 150
    with pytest.raises(GraphError, match="use method='mc'"):
        g.risk({}, "ml", method="exact", max_exact_events=16)
    with pytest.raises(GraphError, match="samples"):
        g.risk({}, "ml", method="mc", samples=0)
    # a smaller dense graph: exact (by factoring) inside the Monte Carlo interval
    small = _dense(7, 1)
    exact = small.risk({}, "ml", method="exact")
    mc = small.risk({}, "ml", method="mc", samples=40_000, confidence=0.9999)
    assert exact.method == "exact" and mc.ci_low <= exact.p <= mc.ci_high


def test_explicit_monte_carlo_on_a_collapsible_graph_reports_the_exact_value():
    r = fig3a(0.3, 0.6, 0.5).risk({"B": 1, "D_M": 1}, "ss", method="mc", samples=1000)
    assert r.method == "exact" and r.p == pytest.approx(0.3 + 0.6 * 0.5 - 0.3 * 0.6 * 0.5)


# ---------------------------------------------------------------------------------------------
# random DAGs
# ---------------------------------------------------------------------------------------------


@st.composite
def random_graphs(draw, max_nodes: int = 7):
    """A random stack: nodes n0..n{k-1} in topological order, n{k-1} the sink (every other node
    without a child feeds it), a covered node, a monitor fed by nodes not below the covered one,
    random M2S proposals, intrinsic p and f drawn from {0, 1, random}."""
    k = draw(st.integers(3, max_nodes))
    names = [f"n{i}" for i in range(k)]
    fval = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.05, 0.95))
    edges = {}
    for j in range(1, k):
        for i in range(j):
            if draw(st.booleans()):
                edges[(names[i], names[j])] = draw(fval)
    for i in range(k - 1):
        if not any(u == names[i] for u, _ in edges):
            edges[(names[i], names[-1])] = draw(fval)
    covered = draw(st.sampled_from(names))
    g = nx.DiGraph(list(edges))
    g.add_nodes_from(names)
    below = nx.descendants(g, covered) | {covered}
    allowed = [n for n in names if n not in below]
    mon_parents = draw(st.sets(st.sampled_from(allowed), max_size=2)) if allowed else set()
    for u in mon_parents:
        edges[(u, "mon")] = draw(fval)
    candidates = [n for n in names if n not in mon_parents]
    m2s = sorted(draw(st.sets(st.sampled_from(candidates), max_size=3))) if candidates else []
    m2s_f = {s: draw(fval) for s in m2s}
    intrinsic = {n: draw(st.one_of(st.just(0.0), st.floats(0.05, 0.6))) for n in names}
    intrinsic["mon"] = draw(st.one_of(st.just(0.0), st.floats(0.05, 0.3)))
    evidence = {n: draw(st.integers(0, 1)) for n in draw(st.sets(st.sampled_from(names + ["mon"]), max_size=2))}
    graph = AutonomyGraph(intrinsic, [(u, v, f) for (u, v), f in edges.items()], covered, "mon", m2s, m2s_f)
    return graph, evidence


def brute_force(graph: AutonomyGraph, evidence: dict, arch: str) -> float:
    """Reference: enumerate every intrinsic and edge event by itertools.product, evaluate the
    docs/design.md semantics by recursion — no pruning, no constant folding."""
    cov, mon = graph.covered, graph.monitor
    edges = [(e.source, e.target, e.f) for e in graph.edges]
    if arch == "ml":
        edges = [e for e in edges if e[1] != mon]
    if arch == "ss":
        rejected = {s for s, v in graph.verdicts().items() if v.status == "rejected"}
        edges += [(s, mon, graph.m2s_f[s]) for s in graph.m2s if s not in rejected]
    events = [("i", n, q) for n, q in graph.intrinsic.items()] + [("e", (u, v), f) for u, v, f in edges]
    random_ev = [e for e in events if 0.0 < e[2] < 1.0]
    fixed = {(e[0], e[1]): e[2] == 1.0 for e in events if not 0.0 < e[2] < 1.0}
    total = 0.0
    for bits in itertools.product((False, True), repeat=len(random_ev)):
        weight = 1.0
        on = dict(fixed)
        for (kind, key, q), b in zip(random_ev, bits):
            weight *= q if b else 1.0 - q
            on[(kind, key)] = b
        memo: dict = {}

        def val(n):
            if n not in memo:
                if n in evidence:
                    memo[n] = bool(evidence[n])
                else:
                    x = on[("i", n)]
                    for u, v, _f in edges:
                        if v == n and on[("e", (u, v))]:
                            x = x or (val(u) if v == mon else out(u))
                    memo[n] = x
            return memo[n]

        def out(n):
            return val(n) and val(mon) if (n == cov and arch != "ml") else val(n)

        if out(graph.sink):
            total += weight
    return total


def _random_event_count(graph: AutonomyGraph) -> int:
    fs = [e.f for e in graph.edges] + list(graph.m2s_f.values()) + list(graph.intrinsic.values())
    return sum(1 for f in fs if 0.0 < f < 1.0)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(random_graphs())
def test_classification_agrees_with_networkx_reachability(case):
    graph, _ = case
    g = graph.to_networkx()
    closure = nx.transitive_closure_dag(g)
    classes = graph.classify()
    cov = graph.covered
    for n, c in classes.items():
        if n == cov:
            assert c == "covered"
        elif n == graph.monitor:
            assert c == "monitor"
        elif nx.has_path(g, n, cov):
            assert c == "upstream" and closure.has_edge(n, cov)
        elif nx.has_path(g, cov, n):
            assert c == "downstream" and closure.has_edge(cov, n)
        else:
            assert c == "independent" and not closure.has_edge(n, cov) and not closure.has_edge(cov, n)
    expected = {"independent": "admissible", "upstream": "inadmissible", "downstream": "inadmissible", "covered": "inadmissible"}
    for s, v in graph.verdicts().items():
        # an independent source with a faultable input shared with D_M is inadmissible (common cause)
        common = (nx.ancestors(g, s) & nx.ancestors(g, cov)) - graph.assumed_fault_free
        want = "inadmissible" if classes[s] == "independent" and common else expected[classes[s]]
        assert v.node_class == classes[s] and v.verdict == want
        if v.verdict == "inadmissible":
            w = v.witness
            if classes[s] == "independent":  # common cause: E ⇝ s → D_S ⇝ sink, E a shared input
                assert w[0] in common and nx.has_path(g, w[0], cov)
                head = w[: w.index(s) + 1]
                assert all(g.has_edge(a, b) for a, b in zip(head, head[1:]))
                w = w[w.index(s):]
            assert w[0] == s and w[1] == graph.monitor
            if v.status == "rejected":
                assert w[-1] == s  # a cycle through the pair
            else:
                assert w[-1] == graph.sink or (w[-1] == graph.monitor and cov == graph.sink)
            # every step after the monitor is a real edge, starting from the covered node's output
            steps = [cov, *w[2:]]
            assert all(g.has_edge(a, b) for a, b in zip(steps, steps[1:]))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(random_graphs(max_nodes=6))
def test_exact_matches_brute_force_enumeration(case):
    graph, evidence = case
    assume(_random_event_count(graph) <= 12)
    for arch in ("ml", "ps", "ss"):
        got = graph.risk(evidence, arch, method="exact").p
        assert got == pytest.approx(brute_force(graph, evidence, arch), abs=1e-10), arch


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(random_graphs(max_nodes=6))
def test_factoring_matches_brute_force_enumeration(case):
    """Force the pivot/condition/reduce path down to circuits of <= 1 event."""
    graph, evidence = case
    assume(_random_event_count(graph) <= 12)
    with mock.patch.object(faultgraph.circuit, "_LEAF_EVENTS", 1):
        for arch in ("ml", "ps", "ss"):
            got = graph.risk(evidence, arch, method="exact").p
            assert got == pytest.approx(brute_force(graph, evidence, arch), abs=1e-10), arch


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(random_graphs())
def test_monte_carlo_agrees_with_exact_within_its_interval(case):
    graph, evidence = case
    for arch in ("ml", "ps", "ss"):
        exact = graph.risk(evidence, arch, method="exact")
        mc = graph.risk(evidence, arch, method="mc", samples=20_000, seed=7, confidence=0.9999)
        assert mc.ci_low <= exact.p <= mc.ci_high, (arch, exact.p, mc)
        assert mc.ci_low <= mc.p <= mc.ci_high


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_graphs())
def test_theorem2_and_theorem4_on_random_graphs(case):
    """Only D_M faulty (no other fault anywhere): PS and SS with admissible sources keep the sink
    fault-free; an upstream source E makes P_SS(sink | D_M=1, E=1) > 0 when every f is positive."""
    graph, _ = case
    clean = AutonomyGraph(
        {n: 0.0 for n in graph.nodes},
        graph.edges,
        graph.covered,
        graph.monitor,
        [s for s, v in graph.verdicts().items() if v.admissible],
        {s: f for s, f in graph.m2s_f.items() if graph.verdicts()[s].admissible},
    )
    only_dm = {graph.covered: 1}
    assert clean.risk(only_dm, "ps", method="exact").p == 0.0
    assert clean.risk(only_dm, "ss", method="exact").p == 0.0
    positive = AutonomyGraph(
        {n: 0.0 for n in graph.nodes},
        [(e.source, e.target, max(e.f, 0.3)) for e in graph.edges],
        graph.covered,
        graph.monitor,
        graph.m2s,
        {s: max(f, 0.3) for s, f in graph.m2s_f.items()},
    )
    g = graph.to_networkx()
    cut = g.copy()
    cut.remove_node(graph.covered)
    for s, v in positive.verdicts().items():
        if v.node_class == "upstream":
            ev = {graph.covered: 1, s: 1}
            assert positive.risk(ev, "ss", method="exact").p > 0.0
            # as in Fig. 3b: when E reaches the sink only through D_M and D_S has no other input,
            # PS keeps the guarantee (0) that the M2S edge breaks
            if not g.in_degree(graph.monitor) and graph.sink != graph.covered and not nx.has_path(cut, s, graph.sink):
                assert positive.risk(ev, "ps", method="exact").p == 0.0


def test_no_proposals_means_ss_equals_ps_and_exit_0():
    g = AutonomyGraph({"B": 0.2, "D_M": 0.3, "D_S": 0.0, "A": 0.0}, [("B", "A", 0.5), ("D_M", "A", 0.5)], "D_M", "D_S")
    report = g.check()
    assert report.verdicts == {} and report.exit_code == 0
    assert report.risk["ss"].p == report.risk["ps"].p == pytest.approx(0.2 * 0.5)


def test_to_networkx_per_architecture():
    g = AutonomyGraph(
        ["L", "B", "D_M", "C", "D_S", "A"],
        [("L", "D_S", 1.0), ("L", "D_M", 1.0), ("B", "A", 0.3), ("D_M", "C", 0.8), ("C", "A", 0.6)],
        "D_M", "D_S", ["B", "C"],
    )
    assert "D_S" not in g.to_networkx("ml")
    assert set(g.to_networkx("ps").predecessors("D_S")) == {"L"}
    ss = g.to_networkx("ss")
    assert set(ss.predecessors("D_S")) == {"L", "B"}  # C is rejected (downstream): left out
    assert ss.edges["B", "D_S"]["kind"] == "m2s" and ss.edges["L", "D_S"]["kind"] == "depend"


def _shared_backbone(fault_free=()):
    return AutonomyGraph.from_dict({
        "nodes": ["camera", "backbone", "lanes", "obstacles", "safety", "planner"],
        "edges": [{"from": "camera", "to": "backbone", "f": 0.9}, {"from": "backbone", "to": "lanes", "f": 0.8},
                  {"from": "backbone", "to": "obstacles", "f": 0.8}, {"from": "lanes", "to": "planner", "f": 0.7},
                  {"from": "obstacles", "to": "planner", "f": 0.6}],
        "simplex": {"covered": "obstacles", "monitor": "safety"},
        "m2s": ["lanes"], "m2s_f": {"lanes": 0.5},
        "assumed_fault_free": list(fault_free),
    })


def test_shared_faultable_input_makes_an_independent_source_inadmissible():
    """lanes is independent of obstacles (Definition 2) but both come from one backbone: a backbone
    fault with D_M faulty reaches the sink through the M2S edge under SS, never under PS."""
    g = _shared_backbone(["camera"])
    v = g.verdicts()["lanes"]
    assert g.classify()["lanes"] == "independent" and v.verdict == "inadmissible"
    assert v.witness == ("backbone", "lanes", "safety", "planner")
    ev = {"obstacles": 1, "backbone": 1}
    assert g.risk(ev, "ps").p == pytest.approx(0.8 * 0.7)  # backbone -> lanes -> planner only
    # SS adds backbone -> lanes -> safety (faulty monitor) -> pair output -> planner
    assert g.risk(ev, "ss").p > g.risk(ev, "ps").p
    # the camera alone is shared too, but declared fault-free: only the backbone is named
    assert "['backbone']" in v.reason


def test_fault_free_shared_inputs_keep_an_independent_source_admissible():
    g = AutonomyGraph.from_dict({
        "nodes": ["camera", "lanes", "obstacles", "safety", "planner"],
        "edges": [{"from": "camera", "to": "lanes"}, {"from": "camera", "to": "obstacles"},
                  {"from": "lanes", "to": "planner"}, {"from": "obstacles", "to": "planner"}],
        "simplex": {"covered": "obstacles", "monitor": "safety"}, "m2s": ["lanes"],
    })
    assert g.verdicts()["lanes"].verdict == "inadmissible"  # the camera may fail: common cause
    ok = AutonomyGraph.from_dict({**g.to_dict(), "assumed_fault_free": ["camera"]})
    assert ok.verdicts()["lanes"].verdict == "admissible"
    assert AutonomyGraph.from_dict(ok.to_dict()).assumed_fault_free == {"camera"}


@pytest.mark.parametrize("bad, message", [
    (["nope"], "unknown node 'nope'"),
    ("camera", "must be a list"),
    (["obstacles"], "Simplex pair"),
])
def test_assumed_fault_free_validation(bad, message):
    d = _shared_backbone().to_dict()
    d["assumed_fault_free"] = bad
    with pytest.raises(GraphError, match=message):
        AutonomyGraph.from_dict(d)


def test_assumed_fault_free_node_must_have_no_intrinsic_fault():
    d = _shared_backbone().to_dict()
    d["nodes"] = [n if n != "camera" else {"camera": 0.1} for n in d["nodes"]]
    d["assumed_fault_free"] = ["camera"]
    with pytest.raises(GraphError, match="intrinsic fault probability"):
        AutonomyGraph.from_dict(d)
