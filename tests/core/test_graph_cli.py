"""`synsimplex graph check`: the docs/design.md contract (flags, --json, exit codes) on every example."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from synsimplex.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "graphs"

# example -> (exit code, verdicts, classes to check, evidence, risk {arch: value})
EXPECTED = {
    "fig3a-independent.yaml": (
        0, {"B": "admissible"}, {"B": "independent", "A": "downstream"}, "B=1,D_M=1",
        {"ml": 0.3 + 0.6 - 0.3 * 0.6, "ps": 0.3, "ss": 0.3 + 0.6 * 0.5 - 0.3 * 0.6 * 0.5},
    ),
    "fig3b-upstream.yaml": (
        1, {"E": "inadmissible"}, {"E": "upstream"}, "D_M=1,E=1", {"ml": 0.6, "ps": 0.0, "ss": 0.6 * 0.5},
    ),
    "fig3c-downstream.yaml": (
        1, {"C": "inadmissible"}, {"C": "downstream", "B": "independent"}, "D_M=1", {"ps": 0.0, "ss": 0.0},
    ),
    "reference-stack.yaml": (
        0, {"lanes": "admissible"},
        {"lidar": "upstream", "camera": "upstream", "lanes": "independent", "obstacles": "covered",
         "safety": "monitor", "planner": "downstream", "control": "downstream"},
        "obstacles=1,lanes=0", {"ml": 0.8, "ps": 0.0, "ss": 0.0},
    ),
    "end-to-end-stack.yaml": (
        1, {"lanes": "inadmissible"}, {"backbone": "upstream", "lanes": "upstream", "obstacles": "covered"},
        "obstacles=1,lanes=1", {"ml": 1 - 0.2 * 0.2, "ps": 0.8, "ss": 1 - 0.2 * (1 - 0.5 * 0.8)},
    ),
}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("*.yaml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_examples_json(capsys, name):
    code_expected, verdicts, classes, evidence, risk = EXPECTED[name]
    code, out, err = run(capsys, "graph", "check", str(EXAMPLES / name), "--evidence", evidence, "--json")
    assert code == code_expected, err
    data = json.loads(out)
    assert set(data) >= {"classes", "verdicts", "witness", "risk"}
    assert data["verdicts"] == verdicts
    for node, cls in classes.items():
        assert data["classes"][node] == cls
    assert set(data["risk"]) == {"ml", "ps", "ss"}
    for arch, value in risk.items():
        assert data["risk"][arch] == pytest.approx(value, abs=1e-12)
    for source, verdict in verdicts.items():
        assert (data["witness"][source] == []) == (verdict == "admissible")


def test_end_to_end_stack_upstream_link_adds_risk(capsys):
    code, out, _ = run(capsys, "graph", "check", str(EXAMPLES / "end-to-end-stack.yaml"),
                       "--evidence", "obstacles=1,lanes=1", "--json")
    data = json.loads(out)
    assert code == 1 and data["risk"]["ss"] > data["risk"]["ps"]
    assert data["witness"]["lanes"] == ["lanes", "safety", "planner", "control"]


def test_reference_stack_risk_ordering_without_evidence(capsys):
    code, out, _ = run(capsys, "graph", "check", str(EXAMPLES / "reference-stack.yaml"), "--json")
    r = json.loads(out)["risk"]
    assert code == 0 and 0.0 < r["ps"] <= r["ss"] <= r["ml"]


def test_table_output_names_nodes_classes_and_risk(capsys):
    code, out, _ = run(capsys, "graph", "check", str(EXAMPLES / "fig3b-upstream.yaml"), "--evidence", "D_M=1", "--evidence", "E=1")
    assert code == 1
    for text in ("upstream", "inadmissible", "Theorem 4", "E -> D_S -> A", "ML (no monitor)", "SS (monitor + M2S)", "0.3"):
        assert text in out, text


def test_monte_carlo_flag(capsys):
    # the end-to-end stack has a shared random node (backbone): Monte Carlo really samples, and all
    # three architectures share the samples (common random numbers), so the printed PS <= SS <= ML
    path = str(EXAMPLES / "end-to-end-stack.yaml")
    _, out, _ = run(capsys, "graph", "check", path, "--json")
    exact = json.loads(out)["risk"]
    code, out, _ = run(capsys, "graph", "check", path, "--samples", "40000", "--seed", "3",
                       "--confidence", "0.999", "--json")
    data = json.loads(out)
    assert code == 1
    for arch, p_exact in exact.items():
        d = data["risk_details"][arch]
        assert d["method"] == "monte-carlo" and d["samples"] == 40000
        assert d["ci"][0] <= p_exact <= d["ci"][1]
    risk = data["risk"]
    assert risk["ps"] <= risk["ss"] <= risk["ml"]


def test_plot(tmp_path, capsys):
    png = tmp_path / "out" / "graph.png"
    code, out, _ = run(capsys, "graph", "check", str(EXAMPLES / "reference-stack.yaml"), "--plot", str(png))
    assert code == 0 and png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "plot written" in out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--evidence", "Z=1"], "unknown node 'Z'"),
        (["--evidence", "B=2"], "value must be 0 or 1"),
        (["--evidence", "B"], "must look like NODE=0"),
        (["--evidence", "B=1,B=0"], "given twice"),
        (["--samples", "0"], "--samples must be a positive integer"),
    ],
)
def test_invalid_arguments_exit_2(capsys, extra, message):
    code, out, err = run(capsys, "graph", "check", str(EXAMPLES / "fig3a-independent.yaml"), *extra)
    assert code == 2 and out == "" and message in err and err.startswith("error: ")


def test_invalid_files_exit_2(tmp_path, capsys):
    cyclic = tmp_path / "cyclic.yaml"
    cyclic.write_text(
        "nodes: [a, b, D_M, D_S]\nedges:\n  - {from: a, to: b}\n  - {from: b, to: a}\n  - {from: D_M, to: a}\n"
        "simplex: {covered: D_M, monitor: D_S}\n"
    )
    code, out, err = run(capsys, "graph", "check", str(cyclic), "--json")
    assert code == 2 and out == "" and "cycle" in err and "cyclic.yaml" in err
    code, _, err = run(capsys, "graph", "check", str(tmp_path / "missing.yaml"))
    assert code == 2 and "not found" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("nodes: [a\n")
    code, _, err = run(capsys, "graph", "check", str(bad))
    assert code == 2 and "malformed YAML" in err


def test_graph_without_subcommand_prints_help(capsys):
    code, _, err = run(capsys, "graph")
    assert code == 2 and "check" in err
