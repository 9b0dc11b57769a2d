"""`synsimplex graph check STACK.yaml`: fault-graph admissibility of ML-to-safety (M2S) sources.

Classifies every node relative to the covered node D_M (paper Definition 2), gives a verdict per
proposed M2S source (paper Theorems 2 and 4; downstream = rejected) and per ordinary monitor input
(the same gate: no faultable input shared with D_M), and P(sink faulty | evidence) for the ML, PS and
SS architectures, ordered by paper Theorem 3 (docs/faultgraph.md; docs/design.md "Contracts / Graph YAML").

Exit status: 0 every proposed source and monitor input admissible, 1 some inadmissible, 2 invalid input.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from synsimplex.commands import fail


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "graph",
        help="fault-graph admissibility of ML-to-safety links (M2S)",
        description="Fault-graph tools (paper §Method, ML Layer to Safety Layer Communication).",
    )
    p.set_defaults(handler=lambda _args: _no_subcommand(p))
    gsub = p.add_subparsers(dest="graph_command", metavar="SUBCOMMAND")
    c = gsub.add_parser(
        "check",
        help="classify nodes, judge M2S sources, compute ML/PS/SS risk",
        description=(
            "Read an autonomy graph (YAML or JSON: nodes, edges with propagation probability f, "
            "simplex: {covered, monitor}, m2s sources, optional m2s_f), classify every node relative "
            "to the covered node (independent / upstream / downstream), judge each proposed M2S "
            "source and every monitor input and print P(sink faulty | evidence) for ML, PS and SS. "
            "Exit status: 0 all admissible, 1 some inadmissible, 2 invalid input."
        ),
    )
    c.add_argument("graph", metavar="STACK.yaml", help="graph file (.yaml/.yml, or .json)")
    c.add_argument(
        "--evidence",
        action="append",
        default=[],
        metavar="NODE=0|1,...",
        help="fix node faults as an intervention, e.g. --evidence B=1,D_M=1 (repeatable; default: none)",
    )
    c.add_argument("--json", action="store_true", help="print one JSON object (see docs/faultgraph.md)")
    c.add_argument("--plot", metavar="GRAPH.png", help="draw the DAG coloured by class to this PNG")
    c.add_argument(
        "--samples",
        type=int,
        metavar="N",
        help="use Monte Carlo with N samples (default: exact when the graph is small enough, "
        "else Monte Carlo with 200000 samples)",
    )
    c.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    c.add_argument(
        "--confidence", type=float, default=0.95, help="Monte Carlo Wilson interval level (default 0.95)"
    )
    c.set_defaults(handler=_run_check)


def _no_subcommand(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


def parse_evidence(items: list[str]) -> dict[str, int]:
    """``["B=1,D_M=1", "E=0"]`` → ``{"B": 1, "D_M": 1, "E": 0}``; raises ValueError naming the item."""
    out: dict[str, int] = {}
    for chunk in items:
        for raw in chunk.split(","):
            item = raw.strip()
            if not item:
                continue
            name, sep, value = item.partition("=")
            name, value = name.strip(), value.strip()
            if not sep or not name:
                raise ValueError(f"--evidence item {item!r} must look like NODE=0 or NODE=1")
            if value not in ("0", "1"):
                raise ValueError(f"--evidence {name}: value must be 0 or 1, got {value!r}")
            if name in out and out[name] != int(value):
                raise ValueError(f"--evidence {name} given twice with different values")
            out[name] = int(value)
    return out


def _run_check(args: argparse.Namespace) -> int:
    from synsimplex.core.faultgraph import AutonomyGraph, GraphError

    try:
        evidence = parse_evidence(args.evidence)
    except ValueError as exc:
        return fail(str(exc))
    if args.samples is not None and args.samples < 1:
        return fail(f"--samples must be a positive integer, got {args.samples}")
    if not 0.0 < args.confidence < 1.0:
        return fail(f"--confidence must be in (0, 1), got {args.confidence}")
    kwargs: dict[str, Any] = {"seed": args.seed, "confidence": args.confidence}
    if args.samples is not None:
        kwargs.update(method="mc", samples=args.samples)
    try:
        graph = AutonomyGraph.load(args.graph)
        report = graph.check(evidence, **kwargs)
    except GraphError as exc:
        return fail(str(exc))

    if args.plot:
        try:
            from synsimplex.safe_load import check_output_path

            check_output_path(args.plot, (args.graph,), "--plot")  # issue 21
            graph.plot(args.plot, report)
        except OSError as exc:
            return fail(f"--plot {args.plot}: cannot write the image ({exc})")

    if args.json:
        print(json.dumps(report.to_json_dict(), indent=1, allow_nan=False))
        for warning in report.warnings:  # stdout is the JSON: say it where a script's user sees it
            print(f"warning: {warning}", file=sys.stderr)
    else:
        _print_tables(graph, report, args.plot)
    return report.exit_code


def _class_note(graph: Any, node: str, cls: str) -> str:
    cov, mon = graph.covered, graph.monitor
    if cls == "covered":
        return f"D_M, covered by {mon}"
    if cls == "monitor":
        return f"D_S, the monitor of {cov}"
    if cls == "upstream":
        return f"has a path to {cov}"
    if cls == "downstream":
        return f"reachable from {cov}" + (" (sink)" if node == graph.sink else "")
    return f"no path to or from {cov}"


def _print_tables(graph: Any, report: Any, plot_path: str | None) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console(width=140)
    title = escape(f"Fault graph {report.name!r}: D_M = {report.covered}, D_S = {report.monitor}, sink = {report.sink}")
    table = Table(title=title, show_lines=False)
    for col in ("node", "class", "M2S verdict", "reason"):
        table.add_column(col, overflow="fold")
    styles = {"admissible": "green", "inadmissible": "red", "rejected": "red"}
    for node, cls in report.classes.items():
        v = report.verdicts.get(node)
        if v is None:
            table.add_row(escape(node), cls, "—", escape(_class_note(graph, node, cls)))
        else:
            label = v.verdict if v.status != "rejected" else "inadmissible (rejected)"
            witness = f" Witness: {' -> '.join(v.witness)}." if v.witness else ""
            table.add_row(escape(node), cls, f"[{styles[v.status]}]{label}[/]", escape(f"{v.theorem}: {v.reason}{witness}"))
    console.print(table)
    _print_monitor_inputs(console, report)

    ev = ", ".join(f"{k}={v}" for k, v in report.evidence.items())
    title = f"P({report.sink} faulty | do({ev}))" if ev else f"P({report.sink} faulty), no evidence (intrinsic faults only)"
    risk = Table(title=escape(title))
    for col in ("architecture", "P", "method", "interval"):
        risk.add_column(col)
    names = {"ml": "ML (no monitor)", "ps": "PS (monitor, no M2S)", "ss": "SS (monitor + M2S)"}
    for arch, r in report.risk.items():
        if r.method == "exact":
            method = f"exact ({r.n_events} shared events)" if r.n_events else "exact"
            interval = "—"
        else:
            method = f"Monte Carlo ({r.samples} samples)"
            interval = f"[{r.ci_low:.4g}, {r.ci_high:.4g}] ({r.confidence:.0%} Wilson)"
        risk.add_row(names[arch], f"{r.p:.6g}", method, interval)
    console.print(risk)
    for w in report.warnings:
        console.print(f"[yellow]note:[/] {escape(w)}")
    if plot_path:
        console.print(f"plot written to {escape(plot_path)}")
    bad_inputs = [s for s, v in report.monitor_inputs.items() if not v.admissible]
    if bad_inputs:
        console.print(f"[red]inadmissible monitor input(s): {escape(', '.join(bad_inputs))}[/]")
    if not report.verdicts:
        console.print("no M2S sources proposed")
    elif all(v.admissible for v in report.verdicts.values()):
        console.print("[green]all proposed M2S sources are admissible[/]")
    else:
        bad = ", ".join(s for s, v in report.verdicts.items() if not v.admissible)
        console.print(f"[red]inadmissible M2S source(s): {escape(bad)}[/]")


def _print_monitor_inputs(console: Any, report: Any) -> None:
    """One line per ordinary monitor input: its gate verdict and reason (with the witness)."""
    from rich.markup import escape

    for node, v in report.monitor_inputs.items():
        style = "green" if v.admissible else "red"
        witness = f" Witness: {' -> '.join(v.witness)}." if v.witness else ""
        console.print(f"monitor input [bold]{escape(node)}[/]: [{style}]{v.verdict}[/] — {escape(v.reason + witness)}")
