"""Drawing of a fault graph: classes coloured, the Simplex pair boxed, M2S edges dashed (green =
admissible, red = inadmissible), f on every edge (docs/faultgraph.md "Output")."""

from __future__ import annotations

import os
from pathlib import Path

import networkx as nx

from synsimplex.core.faultgraph.schema import GraphStructure
from synsimplex.core.faultgraph.values import GraphReport

_COLOURS = {
    "independent": "#4caf50", "upstream": "#ff9800", "downstream": "#90a4ae",
    "covered": "#e53935", "monitor": "#8e24aa",
}


def _layout(s: GraphStructure) -> tuple[dict[str, tuple[float, float]], dict[str, int], int]:
    """Node positions (layers left to right, the monitor right below D_M), layer per node, columns."""
    g = s.dag
    layer: dict[str, int] = {}
    for depth, generation in enumerate(nx.topological_generations(g.subgraph(n for n in g if n != s.monitor))):
        for n in generation:
            layer[n] = depth
    layer[s.monitor] = layer[s.covered]
    columns: dict[int, list[str]] = {}
    for n in s.intrinsic:
        if n != s.monitor:
            columns.setdefault(layer[n], []).append(n)
    pos: dict[str, tuple[float, float]] = {}
    for x, members in columns.items():
        members.sort(key=lambda n: (n != s.covered, n))
        for i, n in enumerate(members):
            pos[n] = (float(x), -1.6 * i)
    cx, cy = pos[s.covered]
    # the monitor sits right below the covered node; move the others in that column down
    for n in columns[layer[s.covered]]:
        if n != s.covered:
            pos[n] = (pos[n][0], pos[n][1] - 1.6)
    pos[s.monitor] = (cx, cy - 1.2)
    return pos, layer, max(columns) + 1


def plot_graph(s: GraphStructure, report: GraphReport, path: str | os.PathLike[str]) -> Path:
    """Write the PNG (matplotlib, Agg backend) and return its path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib import pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyBboxPatch, Patch

    classes = report.classes
    g = s.dag
    pos, layer, n_cols = _layout(s)
    cx, cy = pos[s.covered]
    node_size = 1900
    fig, ax = plt.subplots(figsize=(max(6.0, 2.2 * n_cols), 5.5))
    pair = FancyBboxPatch((cx - 0.35, cy - 1.65), 0.7, 2.1, boxstyle="round,pad=0.08",
                          fill=False, linestyle="--", edgecolor="#555555", linewidth=1.2)
    ax.add_patch(pair)
    ax.text(cx, cy + 0.62, "Simplex pair", ha="center", va="bottom", fontsize=8, color="#555555")
    _draw_depend_edges(s, ax, pos, layer, node_size)
    _draw_m2s_edges(s, report, ax, pos, node_size)
    nx.draw_networkx_nodes(g, pos, ax=ax, node_size=node_size,
                           node_color=[_COLOURS[classes[n]] for n in g.nodes], edgecolors="black")
    nx.draw_networkx_labels(g, pos, ax=ax, font_size=7)
    handles = [Patch(color=c, label=k) for k, c in _COLOURS.items()]
    handles += [Line2D([0], [0], color="#2e7d32", linestyle="--", label="M2S admissible"),
                Line2D([0], [0], color="#c62828", linestyle="--", label="M2S inadmissible")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    risk = report.risk
    ev = ", ".join(f"{k}={v}" for k, v in report.evidence.items()) or "none"
    ax.set_title(
        f"{s.name or 'autonomy graph'} — P({s.sink} faulty | {ev}): "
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


def _draw_depend_edges(s: GraphStructure, ax, pos, layer, node_size: int) -> None:  # noqa: ANN001 - matplotlib
    # edges skipping a layer are curved so that they do not hide behind collinear ones
    for long_edges, rad in ((False, 0.0), (True, 0.2)):
        chosen = [e for e in s.edges if (abs(layer[e.target] - layer[e.source]) > 1) == long_edges]
        if not chosen:
            continue
        style = f"arc3,rad={rad}"
        nx.draw_networkx_edges(s.dag, pos, edgelist=[(e.source, e.target) for e in chosen], ax=ax,
                               edge_color="#616161", arrows=True, arrowsize=14, node_size=node_size,
                               connectionstyle=style)
        nx.draw_networkx_edge_labels(s.dag, pos, edge_labels={(e.source, e.target): f"{e.f:g}" for e in chosen},
                                     ax=ax, font_size=7, connectionstyle=style)


def _draw_m2s_edges(s: GraphStructure, report: GraphReport, ax, pos, node_size: int) -> None:  # noqa: ANN001
    m2s_graph = nx.DiGraph()
    m2s_graph.add_nodes_from(pos)
    for src in s.m2s:
        m2s_graph.add_edge(src, s.monitor)
    for src in s.m2s:
        colour = "#2e7d32" if report.verdicts[src].admissible else "#c62828"
        nx.draw_networkx_edges(m2s_graph, pos, edgelist=[(src, s.monitor)], ax=ax, edge_color=colour,
                               style="dashed", arrows=True, arrowsize=14, node_size=node_size,
                               connectionstyle="arc3,rad=0.25")
        nx.draw_networkx_edge_labels(m2s_graph, pos, edge_labels={(src, s.monitor): f"M2S {s.m2s_f[src]:g}"},
                                     ax=ax, font_size=7, font_color=colour, connectionstyle="arc3,rad=0.25")
