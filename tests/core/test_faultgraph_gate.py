"""The fault-graph gate on everything the monitor reads (issue 10.8), the evidence warning on an
assumed-fault-free node (issue 11.7) and common random numbers across architectures (issue 11.7).

The gate's oracle is independent of the analysis: a single faultable node E is set faulty in a
deterministic propagation (every f = 1, no other fault) over the file graph plus the non-rejected
M2S edges; if E's fault reaches both D_M and D_S, one common cause defeats the Simplex pair and the
graph must be rejected (exit 1). Each check sits next to a mutant that removes the safeguard.
"""

from __future__ import annotations

import json
from unittest import mock

import hypothesis.strategies as st
import networkx as nx
import pytest
from hypothesis import HealthCheck, assume, given, settings

from synsimplex.cli import main
from synsimplex.core.faultgraph import ARCHITECTURES, AutonomyGraph, GraphError, admissibility

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def shared_e(m2s: list[str], *, fault_free: tuple[str, ...] = (), p_e: float = 0.1) -> AutonomyGraph:
    """Issue 10.8's graph: E feeds D_M and D_S (ordinary edge E -> D_S, or the M2S proposal E)."""
    edges = [("E", "D_M", 1.0), ("D_M", "A", 1.0)]
    if not m2s:
        edges.append(("E", "D_S", 1.0))
    return AutonomyGraph({"E": p_e, "D_M": 0.0, "D_S": 0.0, "A": 0.0}, edges, "D_M", "D_S", m2s,
                         assumed_fault_free=fault_free)


def test_shared_input_through_an_ordinary_edge_is_inadmissible():
    g = shared_e([])
    report = g.check({"D_M": 1, "E": 1})
    gate = report.monitor_inputs["E"]
    assert gate.verdict == "inadmissible" and gate.shared == ("E",) and gate.witness == ("E", "D_S", "A")
    assert report.exit_code == 1
    # the reason states the computed PS risk (1 with f = 1), not a fixed sentence
    assert "under PS itself is 1" in gate.reason and "guarantees 0" not in gate.reason
    assert report.risk["ps"].p == pytest.approx(1.0)


def test_the_same_dependence_under_m2s_is_inadmissible():
    g = shared_e(["E"])
    report = g.check()
    assert report.verdicts["E"].verdict == "inadmissible" and report.exit_code == 1
    assert not report.monitor_inputs  # no ordinary monitor input left
    reason = report.verdicts["E"].reason
    assert "= 1 under SS using 'E' against 0 under PS" in reason and "guarantees 0" not in reason


def test_a_shared_input_declared_fault_free_is_admissible():
    # assumed_fault_free requires p = 0 (a node with p = 0.1 cannot be assumed fault-free: exit 2)
    with pytest.raises(GraphError, match="intrinsic fault probability"):
        shared_e([], fault_free=("E",))
    g = shared_e([], fault_free=("E",), p_e=0.0)
    report = g.check()
    assert report.monitor_inputs["E"].admissible and report.exit_code == 0


def test_a_common_ancestor_of_an_ordinary_input_is_caught_and_fault_free_sensors_pass():
    # S (a sensor) -> L -> D_S and S -> D_M: L is not upstream of D_M, but S is shared
    nodes = {"S": 0.0, "L": 0.0, "D_M": 0.0, "D_S": 0.0, "A": 0.0}
    edges = [("S", "L"), ("L", "D_S"), ("S", "D_M"), ("D_M", "A")]
    g = AutonomyGraph(nodes, edges, "D_M", "D_S")
    assert g.monitor_inputs()["L"].shared == ("S",) and g.check().exit_code == 1
    g = AutonomyGraph(nodes, edges, "D_M", "D_S", assumed_fault_free=["S"])
    assert g.monitor_inputs()["L"].admissible and g.check().exit_code == 0


def test_cli_exit_codes_of_the_gate(tmp_path, capsys):
    path = tmp_path / "shared.yaml"
    path.write_text(json.dumps(shared_e([]).to_dict()))
    assert main(["graph", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "monitor input E: inadmissible" in out and "inadmissible monitor input(s): E" in out
    assert main(["graph", "check", str(path), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["monitor_inputs"]["E"]["verdict"] == "inadmissible"


def test_mutant_without_the_monitor_input_gate_passes_the_issue_graph():
    # the safeguard removed: the graph of issue 10.8 exits 0 again, which the tests above reject
    with mock.patch.object(admissibility, "shared_faultable_inputs", lambda s, source: []):
        assert shared_e([]).check().exit_code == 0
        assert not oracle_admissible(shared_e([]))


# ---------------------------------------------------------------------------------------------
# property: the gate against the single-common-cause oracle on random DAGs
# ---------------------------------------------------------------------------------------------


def oracle_admissible(g: AutonomyGraph) -> bool:
    """Independent of the analysis: no M2S source downstream of D_M (a cycle through the pair), and
    no single faultable node whose fault, propagated with f = 1, reaches both D_M and D_S."""
    file_graph = nx.DiGraph()
    file_graph.add_nodes_from(g.nodes)
    file_graph.add_edges_from((e.source, e.target) for e in g.edges)
    below = nx.descendants(file_graph, g.covered)
    if any(src in below for src in g.m2s):
        return False
    model = file_graph.copy()
    model.remove_edges_from(list(model.out_edges(g.covered)))  # D_M's output is the pair's, not D_M's fault
    model.add_edges_from((src, g.monitor) for src in g.m2s)  # an M2S edge reads D_M's own fault
    for e in g.nodes:
        if e in g.assumed_fault_free or e == g.monitor:
            continue
        faulty = {e}
        for n in nx.topological_sort(model):
            if n != e and any(parent in faulty for parent in model.predecessors(n)):
                faulty.add(n)
        if g.covered in faulty and g.monitor in faulty:
            return False
    return True


@st.composite
def random_stack(draw):
    n = draw(st.integers(4, 7))
    names = [f"n{i}" for i in range(n)]
    sink = names[-1]
    covered = draw(st.sampled_from(names[:-1]))
    monitor = draw(st.sampled_from([x for x in names[:-1] if x != covered]))
    edges = set()
    for i, u in enumerate(names[:-1]):
        if u == monitor:
            continue
        later = [v for v in names[i + 1:] if v != monitor]
        edges.add((u, draw(st.sampled_from(later))))  # no other sink than the last node
        for v in draw(st.lists(st.sampled_from(later), max_size=2)):
            edges.add((u, v))
    feeders = [u for u in names if u not in (monitor, sink)]
    for u in draw(st.lists(st.sampled_from(feeders), max_size=2, unique=True)):
        edges.add((u, monitor))
    m2s = draw(st.lists(st.sampled_from([u for u in names if u != monitor and (u, monitor) not in edges]),
                        max_size=2, unique=True))
    free = draw(st.lists(st.sampled_from([u for u in names if u not in m2s]), max_size=2, unique=True))
    try:
        return AutonomyGraph(names, sorted(edges), covered, monitor, m2s, assumed_fault_free=free)
    except GraphError:
        assume(False)


@SETTINGS
@given(random_stack())
def test_gate_agrees_with_the_single_common_cause_oracle(g):
    assert (g.check().exit_code == 0) == oracle_admissible(g)


# ---------------------------------------------------------------------------------------------
# evidence on an assumed-fault-free node; common random numbers
# ---------------------------------------------------------------------------------------------


def test_evidence_on_an_assumed_fault_free_node_warns(capsys):
    path = "examples/graphs/reference-stack.yaml"
    code = main(["graph", "check", path, "--evidence", "camera=1", "--json"])
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert code == 0  # a warning, not a refusal: the what-if is legitimate, the verdicts just do not cover it
    assert data["risk"]["ss"] > data["risk"]["ps"]
    assert any("camera=1 contradicts assumed_fault_free" in w and "exceeds PS" in w for w in data["warnings"])
    assert "warning: evidence camera=1 contradicts assumed_fault_free" in captured.err
    # no such warning without evidence on a declared node
    main(["graph", "check", path, "--evidence", "obstacles=1", "--json"])
    assert not json.loads(capsys.readouterr().out)["warnings"]


def _equal_ps_ss_graph() -> AutonomyGraph:
    # the M2S edge never propagates (f = 0): PS and SS are the same model, any difference is noise
    nodes = {"B": 0.3, "C": 0.4, "D_M": 0.5, "D_S": 0.0, "A": 0.0}
    edges = [("B", "A", 0.7), ("C", "A", 0.6), ("D_M", "A", 0.8), ("B", "C", 0.5)]
    return AutonomyGraph(nodes, edges, "D_M", "D_S", ["B"], {"B": 0.0})


@SETTINGS
@given(random_stack(), st.integers(0, 2**31 - 1), st.integers(50, 400))
def test_monte_carlo_estimates_keep_ps_le_ss_le_ml(g, seed, samples):
    risk = g.risks({}, method="mc", samples=samples, seed=seed)
    assert risk["ps"].p <= risk["ss"].p <= risk["ml"].p


def test_common_random_numbers_on_a_graph_where_ps_equals_ss():
    g = _equal_ps_ss_graph()
    for seed in range(20):
        risk = g.risks({}, method="mc", samples=500, seed=seed)
        assert risk["ps"].p == risk["ss"].p <= risk["ml"].p
        assert all(risk[a].method == "monte-carlo" for a in ARCHITECTURES)


def test_mutant_independent_samples_per_architecture_break_the_ordering():
    # what the code did before: each architecture its own samples. Within a few seeds the printed
    # PS exceeds SS, which the property above would have caught
    g = _equal_ps_ss_graph()
    broken = 0
    for seed in range(20):
        ps = g.risk({}, "ps", method="mc", samples=500, seed=seed).p
        ss = g.risk({}, "ss", method="mc", samples=500, seed=seed + 1000).p
        broken += ps > ss
    assert broken > 0
