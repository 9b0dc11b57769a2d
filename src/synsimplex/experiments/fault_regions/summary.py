"""summary.json and table.md of the fault-regions study (collisions k/n with Wilson 95 % intervals,
completion, the Theorem 4 ordering check; docs/beyond-the-paper.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from synsimplex.experiments.fault_regions.cells import ARCH_LABELS, ZONES_ONLY, _arch_key, _cell_sort_key, parse_cell
from synsimplex.experiments.fault_regions.stats import _truthy, ordering_check, rate_cell


def summarize_regions(records: Iterable[Mapping[str, Any]], meta: Mapping[str, Any] | None = None) -> dict:
    """summary.json of the regions study.

    ``{"cells": {cell: {"experiment", "region", "kind", "by_architecture": {arch: {"collisions":
    rate_cell, "completed": rate_cell, "TC", "CR", "end_reasons", "first_critical_levels"}},
    "ordering": {"ss-m2s": ordering_check, "ss": ordering_check}}}, "regions": {experiment:
    {region: {arch: rate_cell}}} (kinds pooled), "meta": meta}``.
    """
    from synsimplex.sim.metrics import group_metrics

    by_cell: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    for r in records:
        by_cell.setdefault(str(r["experiment"]), {}).setdefault(str(r["architecture"]), []).append(r)
    cells: dict[str, Any] = {}
    pooled: dict[str, dict[str, dict[str, list[int]]]] = {}
    for name in sorted(by_cell, key=_cell_sort_key):
        exp, region, kind = parse_cell(name)
        archs = by_cell[name]
        entry: dict[str, Any] = {"experiment": exp, "region": region, "kind": kind, "by_architecture": {}}
        counts: dict[str, int] = {}
        for arch in sorted(archs, key=_arch_key):
            rs = archs[arch]
            n = len(rs)
            k = sum(1 for r in rs if _truthy(r.get("collided")))
            done = sum(1 for r in rs if _truthy(r.get("completed")))
            m = group_metrics(rs)
            levels: dict[str, int] = {}
            for r in rs:
                lv = r.get("first_critical_level")
                levels[str(lv)] = levels.get(str(lv), 0) + 1
            entry["by_architecture"][arch] = {
                "collisions": rate_cell(k, n), "completed": rate_cell(done, n), "CR": m["CR"], "TC": m["TC"],
                "RCR": m["RCR"], "end_reasons": m["end_reasons"], "first_critical_levels": dict(sorted(levels.items())),
            }
            counts[arch] = k
            acc = pooled.setdefault(exp, {}).setdefault(region, {}).setdefault(arch, [0, 0])
            acc[0] += k
            acc[1] += n
        entry["ordering"] = {ss: ordering_check(counts, ss) for ss in ("ss-m2s", "ss", ZONES_ONLY) if ss in counts}
        cells[name] = entry
    regions = {exp: {reg: {a: rate_cell(k, n) for a, (k, n) in sorted(archs.items(), key=lambda kv: _arch_key(kv[0]))}
                     for reg, archs in sorted(by_reg.items())}
               for exp, by_reg in pooled.items()}
    for exp, by_reg in regions.items():
        for reg, archs in by_reg.items():
            counts = {a: c["k"] for a, c in archs.items()}
            archs_order = {ss: ordering_check(counts, ss) for ss in ("ss-m2s", "ss", ZONES_ONLY) if ss in counts}
            by_reg[reg] = {"by_architecture": archs, "ordering": archs_order}
    return {"cells": cells, "regions": regions, "meta": dict(meta or {})}


def _cell_text(c: Mapping[str, Any]) -> str:
    lo, hi = c["ci95"]
    return f"{c['k']}/{c['n']} [{lo:.2f}, {hi:.2f}]"


def _order_text(o: Mapping[str, Any] | None) -> str:
    if not o or o.get("holds") is None:
        return "n/a"
    return ("holds" if o["holds"] else "FAILS") + f" ({o['chain']})"


def regions_table_md(summary: Mapping[str, Any]) -> str:
    """table.md of the regions study: collisions per cell and architecture (k/n [Wilson 95 %]),
    completion, and the Theorem 4 ordering check."""
    cells = summary.get("cells", {})
    archs = sorted({a for c in cells.values() for a in c["by_architecture"]}, key=_arch_key)
    orders = [ss for ss in ("ss-m2s", "ss", ZONES_ONLY) if ss in archs]
    lines = [
        "# Fault regions in closed loop (paper Fig. \"ML fault regions\")",
        "",
        "Collisions: runs that collided / runs [Wilson 95 % interval]. r1 = obstacle-detection fault only "
        "(inside the guarantee), r2 = lane + obstacle faults, r3 = lane fault only. Ordering = PS ≤ SS ≤ ML "
        "on the collision counts (Theorem 4).",
        "",
        "| Exp | region | lane fault | " + " | ".join(ARCH_LABELS.get(a, a) for a in archs)
        + " | " + " | ".join(f"PS ≤ {ARCH_LABELS[ss]} ≤ ML" for ss in orders) + " |",
        "|:--|:--|:--|" + "--:|" * len(archs) + ":--|" * len(orders),
    ]
    for name, c in cells.items():
        row = [c["experiment"], c["region"], c["kind"] or "none"]
        row += [_cell_text(c["by_architecture"][a]["collisions"]) if a in c["by_architecture"] else "–" for a in archs]
        row += [_order_text(c["ordering"].get(ss)) for ss in orders]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Pooled over lane-fault kinds", "",
              "| Exp | region | " + " | ".join(ARCH_LABELS.get(a, a) for a in archs) + " | "
              + " | ".join(f"PS ≤ {ARCH_LABELS[ss]} ≤ ML" for ss in orders) + " |",
              "|:--|:--|" + "--:|" * len(archs) + ":--|" * len(orders)]
    for exp, by_reg in summary.get("regions", {}).items():
        for reg, g in by_reg.items():
            row = [exp, reg] + [_cell_text(g["by_architecture"][a]) if a in g["by_architecture"] else "–" for a in archs]
            row += [_order_text(g["ordering"].get(ss)) for ss in orders]
            lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Route completion (runs that completed / runs)", "",
              "| Exp | region | lane fault | " + " | ".join(ARCH_LABELS.get(a, a) for a in archs) + " |",
              "|:--|:--|:--|" + "--:|" * len(archs)]
    for name, c in cells.items():
        row = [c["experiment"], c["region"], c["kind"] or "none"]
        row += [f"{c['by_architecture'][a]['completed']['k']}/{c['by_architecture'][a]['completed']['n']}"
                if a in c["by_architecture"] else "–" for a in archs]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "## Response at the first critical tick (SS(M2S): brake = zone 1, throttle_release = zone 2, "
              "none = zone 3; None = never critical)", "",
              "| Exp | region | lane fault | PS | SS(M2S) | SS(M2S) zones only |", "|:--|:--|:--|:--|:--|:--|"]
    for name, c in cells.items():
        row = [c["experiment"], c["region"], c["kind"] or "none"]
        for a in ("ps", "ss-m2s", ZONES_ONLY):
            g = c["by_architecture"].get(a)
            row.append(", ".join(f"{k}: {v}" for k, v in g["first_critical_levels"].items()) if g else "–")
        lines.append("| " + " | ".join(row) + " |")
    from synsimplex.experiments.report import study_meta_footer

    lines += study_meta_footer(summary.get("meta", {}))
    return "\n".join(lines) + "\n"


def write_regions_report(out_dir: Path | str, records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Path]:
    """Write summary.json, table.md and runs.csv of the regions study (atomic)."""
    from synsimplex.experiments.report import write_study_report

    summary = summarize_regions(records, meta)
    return write_study_report(out_dir, records, summary, regions_table_md(summary))
