"""What a search found (docs/experiments.md "Falsification by search"): the ``search`` section of
``summary.json``, its lines in ``summary.md`` and the convergence plot ``convergence.png``."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from synsimplex.experiments.search.robustness import OUT_OF_ENVELOPE_M, counts_as_counterexample

#: draws listed with their reproduce commands, least robust first
TOP_DRAWS = 10


def first_counterexample(records: Sequence[Mapping[str, Any]], exempt: bool) -> int | None:
    """The 1-based position, in evaluation order, of the first counterexample episode (None: none)."""
    return next((n for n, r in enumerate(records, 1) if counts_as_counterexample(r, exempt)), None)


def search_summary(result: Any, method: str, budget: int, exempt: bool) -> dict:
    """The ``search`` section: method, dimensions, episodes, the robustness found (least value, first
    counterexample, counterexamples), the convergence (episodes, value, best so far per draw) and the
    :data:`TOP_DRAWS` least robust draws with their reproduce commands."""
    by_key = {r["key"]: r for r in result.records}
    convergence, best, used = [], math.inf, 0
    for ev in result.evaluations:
        used += len(ev.keys)
        best = min(best, ev.value)
        convergence.append([used, _num(ev.value), _num(best)])
    ranked = sorted(result.evaluations, key=lambda ev: (ev.value, ev.index))[:TOP_DRAWS]
    top = []
    for ev in ranked:
        recs = [by_key[k] for k in ev.keys]
        top.append({"draw": ev.index, "generation": ev.generation, "value_m": _num(ev.value),
                    "episodes": [{"architecture": r.get("architecture"), "robustness_m": r.get("robustness_m"),
                                  "gap_robustness_m": r.get("gap_robustness_m"),
                                  "coverage_margin_m": r.get("coverage_margin_m"),
                                  "coverage_depth_m": r.get("coverage_depth_m"), "end_reason": r.get("end_reason"), "contact_speed_mps": r.get("contact_speed_mps"),
                                  "in_envelope": r.get("param_in_envelope"), "command": r.get("command")}
                                 for r in recs]})
    n_ce = sum(1 for r in result.records if counts_as_counterexample(r, exempt))
    return {
        "method": method, "budget": budget, "batch": result.batch, "episodes": len(result.records),
        "draws": len(result.evaluations), "generations": (result.evaluations[-1].generation + 1) if result.evaluations else 0,
        "dimensions": [{"label": d.label, "kind": d.kind, "low": d.low, "high": d.high} for d in result.dims],
        "min_value_m": _num(best) if result.evaluations else None,
        "first_counterexample_episode": first_counterexample(result.records, exempt),
        "counterexamples": n_ce, "envelope_exempt": exempt, "out_of_envelope_value_m": OUT_OF_ENVELOPE_M,
        "convergence": convergence, "least_robust": top,
    }


def _num(x: float) -> float | None:
    return round(float(x), 6) if isinstance(x, (int, float)) and math.isfinite(x) else None


def search_md(s: Mapping[str, Any]) -> str:
    """The summary.md section of a search."""
    lines = ["", f"## Search: {s['method']}", "",
             f"_{s['episodes']} episodes in {s['draws']} draws, {s['generations']} generations of {s['batch']}; "
             f"least robustness {s['min_value_m']} m (negative = collision); first counterexample at episode "
             f"{s['first_counterexample_episode'] or '—'}; {s['counterexamples']} counterexamples_", "",
             "Dimensions: " + "; ".join(f"{d['label']} ({d['kind']} {d['low']:g}–{d['high']:g})" for d in s["dimensions"]),
             "", "Value = min(gap part, coverage part) (experiments/search/robustness.py; — = the part never applied)",
             "", "| draw | value, m | gap part, m | coverage part, m | end | command |", "|--:|--:|--:|--:|:--|:--|"]
    for t in s["least_robust"]:
        for e in t["episodes"]:
            gap, cov = (e.get(k) for k in ("gap_robustness_m", "coverage_margin_m"))
            lines.append(f"| {t['draw']} | {t['value_m']} | {'—' if gap is None else gap} | {'—' if cov is None else cov} "
                         f"| {e['end_reason']} | `{e['command']}` |")
    return "\n".join(lines) + "\n"


def convergence_figure(runs: Mapping[str, Sequence[Sequence[float | None]]], title: str = "") -> Any:
    """Best robustness so far (line) and each draw's value (dots) over the episodes, one colour per
    run (``runs``: label → the ``convergence`` rows); out-of-envelope values are left out."""
    from synsimplex.experiments.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for k, (label, rows) in enumerate(runs.items()):
        colour = f"C{k}"
        xs = [r[0] for r in rows]
        ax.step(xs, [r[2] if r[2] is not None else math.nan for r in rows], where="post", color=colour, label=label)
        pts = [(r[0], r[1]) for r in rows if r[1] is not None and r[1] < OUT_OF_ENVELOPE_M]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=8, color=colour, alpha=0.4)
    ax.axhline(0.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel("episodes")
    ax.set_ylabel("robustness, m (min of gap and coverage parts; < 0 = violation)")
    ax.set_title(title or "falsification by search")
    ax.legend(loc="upper right", fontsize=8)
    return fig


def write_search_report(out: Path, summary: Mapping[str, Any]) -> None:
    """Add the ``search`` section to ``out``/summary.json and summary.md, and write
    ``out``/convergence.png (all atomic)."""
    from synsimplex.experiments.campaign_store import atomic_write_text
    from synsimplex.experiments.plots import atomic_savefig, pyplot

    path = out / "summary.json"
    data = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    data["search"] = dict(summary)
    atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True, allow_nan=False) + "\n")
    md = out / "summary.md"
    atomic_write_text(md, (md.read_text(encoding="utf-8") if md.exists() else "") + search_md(summary))
    fig = convergence_figure({summary["method"]: summary["convergence"]}, f"{out.name}: {summary['method']}")
    atomic_savefig(fig, out / "convergence.png")
    pyplot().close(fig)
