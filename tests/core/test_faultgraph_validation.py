"""Graph input validation: every bad input gets a GraphError naming the item (docs/design.md "Errors")."""

from __future__ import annotations

import json
import textwrap

import pytest

from synsimplex.core.faultgraph import AutonomyGraph, Edge, GraphError

GOOD = """
nodes: [B, D_M, D_S, A]
edges:
  - {from: B, to: A, f: 0.3}
  - {from: D_M, to: A, f: 0.6}
simplex: {covered: D_M, monitor: D_S}
m2s: [B]
m2s_f: {B: 0.5}
"""


def load(text: str) -> AutonomyGraph:
    return AutonomyGraph.from_yaml_text(textwrap.dedent(text))


def test_good_graph_loads_and_round_trips():
    g = load(GOOD)
    assert g.nodes == ("B", "D_M", "D_S", "A") and g.sink == "A"
    assert g.edges == (Edge("B", "A", 0.3), Edge("D_M", "A", 0.6))
    assert g.m2s == ("B",) and g.m2s_f == {"B": 0.5}
    again = AutonomyGraph.from_dict(g.to_dict())
    assert again.to_dict() == g.to_dict()


def test_intrinsic_probabilities_in_list_or_mapping_form():
    a = load(GOOD.replace("nodes: [B, D_M, D_S, A]", "nodes: [{B: 0.2}, D_M, D_S, A]"))
    b = load(GOOD.replace("nodes: [B, D_M, D_S, A]", "nodes: {B: 0.2, D_M: 0, D_S: null, A: 0}"))
    assert a.intrinsic == b.intrinsic == {"B": 0.2, "D_M": 0.0, "D_S": 0.0, "A": 0.0}


def test_edge_f_defaults_to_one_and_m2s_f_too():
    g = load(GOOD.replace("{from: B, to: A, f: 0.3}", "{from: B, to: A}").replace("m2s_f: {B: 0.5}", ""))
    assert g.edges[0].f == 1.0 and g.m2s_f == {"B": 1.0}


BAD = [
    # (replacement old -> new in GOOD, expected message fragment)
    ("- {from: D_M, to: A, f: 0.6}", "- {from: D_M, to: A, f: 0.6}\n  - {from: A, to: B, f: 0.5}", "cycle: "),
    ("- {from: D_M, to: A, f: 0.6}", "- {from: D_M, to: A, f: 0.6}\n  - {from: A, to: A}", "self-loop on 'A'"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: Z, f: 0.3}", "unknown node 'Z'"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: A, f: 1.5}", "edges[0] (B -> A).f must be a number in [0, 1], got 1.5"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: A, f: -0.1}", "got -0.1"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: A, f: '0.3'}", "got '0.3' (a string)"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: A, f: .nan}", "got nan"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: A, f: true}", "got True"),
    ("{from: B, to: A, f: 0.3}", "{from: B, to: A, prob: 0.3}", "unknown key(s) ['prob']"),
    ("{from: B, to: A, f: 0.3}", "{to: A, f: 0.3}", "edges[0]: missing 'from'"),
    ("- {from: D_M, to: A, f: 0.6}", "- {from: D_M, to: A, f: 0.6}\n  - {from: B, to: A, f: 0.1}", "duplicate edge"),
    ("nodes: [B, D_M, D_S, A]", "nodes: [B, D_M, D_S, A, B]", "nodes[4]: duplicate node name 'B'"),
    ("nodes: [B, D_M, D_S, A]", "nodes: {B: 0, D_M: 0, D_S: 0, A: 0, B: 0.1}", "duplicate key 'B'"),
    ("nodes: [B, D_M, D_S, A]", "nodes: [B, D_M, D_S, A, yes]", "quote the name"),
    ("nodes: [B, D_M, D_S, A]", "nodes: [{B: 2}, D_M, D_S, A]", "intrinsic fault probability must be a number in [0, 1], got 2"),
    ("nodes: [B, D_M, D_S, A]", "nodes: [B, D_M, D_S, A, C]", "unique downstream sink"),
    ("nodes: [B, D_M, D_S, A]", "nodes: []", "nodes is empty"),
    ("simplex: {covered: D_M, monitor: D_S}", "simplex: {monitor: D_S}", "simplex.covered is missing"),
    ("simplex: {covered: D_M, monitor: D_S}", "simplex: {covered: D_M}", "simplex.monitor is missing"),
    ("simplex: {covered: D_M, monitor: D_S}", "simplex: {covered: X, monitor: D_S}", "simplex.covered: unknown node 'X'"),
    ("simplex: {covered: D_M, monitor: D_S}", "simplex: {covered: D_M, monitor: D_M}", "must be different nodes"),
    ("simplex: {covered: D_M, monitor: D_S}", "simplex: [D_M, D_S]", "simplex must be a mapping"),
    ("- {from: D_M, to: A, f: 0.6}", "- {from: D_M, to: A, f: 0.6}\n  - {from: D_S, to: A, f: 0.6}", "monitor 'D_S' has outgoing edge"),
    ("- {from: D_M, to: A, f: 0.6}", "- {from: D_M, to: A, f: 0.6}\n  - {from: D_M, to: D_S, f: 0.6}", "is the covered node"),
    ("m2s: [B]", "m2s: [Q]", "m2s[0]: unknown node 'Q'"),
    ("m2s: [B]", "m2s: [B, B]", "duplicate M2S source 'B'"),
    ("m2s: [B]", "m2s: [B, D_S]", "is the monitor itself"),
    ("m2s: [B]", "m2s: B", "m2s must be a list"),
    ("m2s_f: {B: 0.5}", "m2s_f: {A: 0.5}", "m2s_f['A']: 'A' is not a proposed M2S source"),
    ("m2s_f: {B: 0.5}", "m2s_f: {B: 'high'}", "m2s_f['B'] must be a number in [0, 1], got 'high' (a string)"),
    ("m2s_f: {B: 0.5}", "m2s_f: {B: 0.5}\nm2S: [A]", "unknown top-level key(s) ['m2S']"),
    ("m2s: [B]", "m2s: [B", "malformed YAML at line"),
]


@pytest.mark.parametrize("old, new, message", BAD, ids=[b[2][:40] for b in BAD])
def test_bad_graphs_name_the_item(old, new, message):
    assert old in GOOD
    with pytest.raises(GraphError) as exc:
        load(GOOD.replace(old, new))
    assert message in str(exc.value)


def test_cycle_message_names_the_cycle():
    with pytest.raises(GraphError, match=r"cycle: (A -> B -> A|B -> A -> B)"):
        load(GOOD.replace("- {from: D_M, to: A, f: 0.6}", "- {from: D_M, to: A, f: 0.6}\n  - {from: A, to: B, f: 0.5}"))


def test_monitor_input_downstream_of_the_covered_node_is_an_error():
    text = """
    nodes: [D_M, C, D_S, A]
    edges:
      - {from: D_M, to: C}
      - {from: C, to: A}
      - {from: C, to: D_S}
    simplex: {covered: D_M, monitor: D_S}
    """
    with pytest.raises(GraphError, match="is downstream of the covered node 'D_M'"):
        load(text)


def test_proposal_duplicating_a_file_edge_into_the_monitor_is_an_error():
    text = """
    nodes: [L, D_M, D_S, A]
    edges:
      - {from: L, to: D_M}
      - {from: L, to: D_S}
      - {from: D_M, to: A}
    simplex: {covered: D_M, monitor: D_S}
    m2s: [L]
    """
    with pytest.raises(GraphError, match="already feeds the monitor"):
        load(text)


def test_files(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(GraphError, match="graph file not found"):
        AutonomyGraph.load(missing)
    with pytest.raises(GraphError, match="not a file"):
        AutonomyGraph.load(tmp_path)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(GraphError, match="empty"):
        AutonomyGraph.load(empty)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(GraphError, match="must be a mapping"):
        AutonomyGraph.load(scalar)
    good_json = tmp_path / "g.json"
    good_json.write_text(json.dumps(load(GOOD).to_dict()))
    assert AutonomyGraph.load(good_json).m2s == ("B",)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"nodes": [')
    with pytest.raises(GraphError, match=r"bad.json: malformed JSON at line 1"):
        AutonomyGraph.load(bad_json)
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("nodes: [a, b\nedges: {")
    with pytest.raises(GraphError, match=r"bad.yaml: malformed YAML"):
        AutonomyGraph.load(bad_yaml)


def test_code_construction_accepts_tuples_and_edges():
    g = AutonomyGraph(["B", ("D_M", 0.1), "D_S", "A"], [("B", "A"), Edge("D_M", "A", 0.5)], "D_M", "D_S")
    assert g.intrinsic["D_M"] == 0.1 and g.edges[0].f == 1.0 and g.m2s == ()
    with pytest.raises(GraphError, match="edges\\[0\\] must be"):
        AutonomyGraph(["A", "B"], ["A->B"], "A", "B")


def test_evidence_validation():
    g = load(GOOD)
    assert g.check_evidence({"B": True, "D_M": 0}) == {"B": 1, "D_M": 0}
    with pytest.raises(GraphError, match="evidence names unknown node 'Z'"):
        g.risk({"Z": 1})
    with pytest.raises(GraphError, match=r"evidence\['B'\] must be 0 or 1, got 2"):
        g.risk({"B": 2})
    with pytest.raises(GraphError, match=r"evidence\['B'\] must be 0 or 1, got 0.5"):
        g.risk({"B": 0.5})
    with pytest.raises(GraphError, match="architecture"):
        g.risk({}, "xx")  # type: ignore[arg-type]
    with pytest.raises(GraphError, match="method"):
        g.risk({}, method="magic")  # type: ignore[arg-type]
