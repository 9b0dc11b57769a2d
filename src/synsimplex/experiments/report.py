"""Result writers of the paper run and of campaigns (docs/design.md "Closed loop and experiments",
"Contracts" / Paper run; paper Table I and the intervention figure of §Results).

Every file is written atomically (temp file in the same folder, fsync, ``os.replace``), so a
reader never sees half a table and an interrupted run leaves the previous file intact.

* :func:`build_summary` / :func:`write_summary_json` — ``summary.json``:
  ``{"exp1": {arch: {"CR", "TC", "RCR", "runs", …}}, "exp2": {…}, "s2m": {…}, "meta": {…}}``.
* :func:`write_table_md` — ``table.md`` in the layout of Table I (rows ml, ps, ss-m2s, ss-s2m,
  ss; CR, TC s, RCR for Exp 1 and Exp 2) plus the S2M planner study and Exp 2 interventions.
* :func:`write_runs_csv` — ``runs.csv``, one row per episode.
* :func:`plot_runs` — speed and obstacle distance over time of one Exp 2 run per architecture.
* :func:`plot_interventions` — mean safety-layer interventions per run by level, Exp 2.
* :func:`write_gif` — an animation of rendered frames (the figures live in :mod:`synsimplex.experiments.plots`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from synsimplex.experiments.campaign import _json_default, atomic_write_text
from synsimplex.experiments.plots import (  # noqa: F401  (re-exported: the report's figures)
    ARCH_LABELS,
    plot_interventions,
    plot_runs,
    write_gif,
)
from synsimplex.sim.metrics import ARCHITECTURE_ORDER, BRANCHES, INTERVENTION_LEVELS, as_record, counts, summarize

#: Study keys of summary.json, in report order.
STUDIES: tuple[str, ...] = ("exp1", "exp2", "s2m")


#: Leading runs.csv columns, in this order; the rest follow sorted.
CSV_HEAD: tuple[str, ...] = (
    "experiment", "architecture", "seed", "collided", "n_collisions", "completed", "time_s", "end_reason",
    *(f"interventions_{k}" for k in INTERVENTION_LEVELS),
    *(f"branches_{k}" for k in BRANCHES),
)

#: Record fields left out of runs.csv (bulky or duplicated).
CSV_SKIP: frozenset[str] = frozenset({"trace", "frames"})


def build_summary(records: Iterable[Any], meta: Mapping[str, Any], studies: Sequence[str] = STUDIES) -> dict:
    """The summary.json object: every study in ``studies`` (empty dict when it has no runs), any
    other experiment found in the records, and ``meta``.

    Each group holds the contract fields ``CR`` (float), ``TC`` (float or ``None``), ``RCR``
    (float), ``runs`` (int), extended with ``collisions``, ``completed``, ``interventions``,
    ``branches`` and ``end_reasons`` (see :func:`synsimplex.sim.metrics.group_metrics`).
    """
    metrics = summarize(records)
    out: dict[str, Any] = {study: metrics.get(study, {}) for study in studies}
    for exp, groups in metrics.items():
        out.setdefault(exp, groups)
    out["meta"] = dict(meta)
    return out


def write_summary_json(summary: Mapping[str, Any], path: Path | str) -> Path:
    """Write ``summary`` as indented JSON (atomic). ``NaN`` is refused (not valid JSON)."""
    text = json.dumps(summary, indent=2, sort_keys=False, allow_nan=False, default=_json_default) + "\n"
    atomic_write_text(Path(path), text)
    return Path(path)


def _fmt(value: float | None, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "N/A"
    return f"{value:.{digits}f}"


def _archs(groups: Mapping[str, Any], order: Sequence[str]) -> list[str]:
    extra = sorted(a for g in groups.values() for a in g if a not in order)
    return list(order) + sorted(set(extra))


def table_md(summary: Mapping[str, Any], architectures: Sequence[str] = ARCHITECTURE_ORDER) -> str:
    """Markdown text of table.md (see module docstring)."""
    exp1, exp2 = summary.get("exp1", {}), summary.get("exp2", {})
    lines = _results_section(exp1, exp2, _archs({"exp1": exp1, "exp2": exp2}, architectures))
    s2m = summary.get("s2m", {})
    if s2m:
        lines += _s2m_section(s2m, _archs({"s2m": s2m}, architectures))
    if exp2:
        lines += _interventions_section(exp2, _archs({"exp2": exp2}, architectures))
    lines += _campaign_meta_footer(summary.get("meta", {}))
    return "\n".join(lines) + "\n"


def _results_section(exp1: Mapping[str, Any], exp2: Mapping[str, Any], archs: Sequence[str]) -> list[str]:
    """The paper Table I rows: CR, TC and RCR of Exp 1 and Exp 2 per architecture."""
    lines = [
        "# Closed-loop results",
        "",
        "Collision rate (CR, collisions per run), time to completion (TC, s, over completed runs only; "
        "N/A when none completed) and route completion rate (RCR) — paper Table I layout.",
        "",
        "| Agent | Exp 1 CR | Exp 1 TC, s | Exp 1 RCR | Exp 2 CR | Exp 2 TC, s | Exp 2 RCR | runs |",
        "|:--|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for arch in archs:
        a, b = exp1.get(arch), exp2.get(arch)
        if a is None and b is None:
            continue
        cells = []
        for g in (a, b):
            cells += [_fmt(g["CR"]), _fmt(g["TC"]), _fmt(g["RCR"])] if g else ["–", "–", "–"]
        runs = "/".join(str(g["runs"]) if g else "0" for g in (a, b))
        lines.append(f"| {ARCH_LABELS.get(arch, arch)} | " + " | ".join(cells) + f" | {runs} |")
    return lines


def _s2m_section(s2m: Mapping[str, Any], archs: Sequence[str]) -> list[str]:
    """The S2M planner study's rows (paper §Results, S2M in nuPlan)."""
    lines = [
        "",
        "## S2M planner study",
        "",
        "In-lane obstacle missed by the ML layer, with a planner that can replan early under the "
        "safety layer's guardrails (paper §Results, S2M in nuPlan: RCR 74 %, 29/39).",
        "",
        "| Agent | CR | TC, s | RCR | completed / runs |",
        "|:--|--:|--:|--:|--:|",
    ]
    return lines + [f"| {ARCH_LABELS.get(arch, arch)} | {_fmt(g['CR'])} | {_fmt(g['TC'])} | "
                    f"{_fmt(g['RCR'])} | {g.get('completed', round(g['RCR'] * g['runs']))}/{g['runs']} |"
                    for arch, g in _present(s2m, archs)]


def _interventions_section(exp2: Mapping[str, Any], archs: Sequence[str]) -> list[str]:
    """Exp 2's mean safety-layer interventions and Algorithm 1 branches per run."""
    lines = [
        "",
        "## Exp 2 safety-layer interventions (mean per run)",
        "",
        "| Agent | " + " | ".join(INTERVENTION_LEVELS) + " | " + " | ".join(BRANCHES) + " |",
        "|:--|" + "--:|" * (len(INTERVENTION_LEVELS) + len(BRANCHES)),
    ]
    for arch, g in _present(exp2, archs):
        iv, br = g.get("interventions", {}), g.get("branches", {})
        lines.append(f"| {ARCH_LABELS.get(arch, arch)} | "
                     + " | ".join(_fmt(iv.get(k, 0.0), 1) for k in INTERVENTION_LEVELS) + " | "
                     + " | ".join(_fmt(br.get(k, 0.0), 1) for k in BRANCHES) + " |")
    return lines


def _present(groups: Mapping[str, Any], archs: Sequence[str]) -> list[tuple[str, Any]]:
    """``(arch, group)`` for each of ``archs`` with a non-empty group, in ``archs`` order."""
    return [(arch, groups[arch]) for arch in archs if groups.get(arch)]


def _campaign_meta_footer(meta: Mapping[str, Any]) -> list[str]:
    """The italic footer line of the run facts (runs, seed, v_max_safe, wall time); none without meta."""
    if not meta:
        return []
    facts = []
    if "runs" in meta:
        facts.append(f"runs per configuration: {meta['runs']}")
    if "s2m_runs" in meta:
        facts.append(f"S2M study runs: {meta['s2m_runs']}")
    if "seed" in meta:
        facts.append(f"base seed: {meta['seed']}")
    if meta.get("v_max_safe_mps") is not None:
        facts.append(f"v_max_safe: {_fmt(meta['v_max_safe_mps'])} m/s")
    if "wall_s" in meta:
        facts.append(f"wall time: {_fmt(meta['wall_s'], 1)} s")
    return ["", "_" + "; ".join(facts) + "_"] if facts else []


def write_table_md(summary: Mapping[str, Any], path: Path | str) -> Path:
    """Write :func:`table_md` to ``path`` (atomic)."""
    atomic_write_text(Path(path), table_md(summary))
    return Path(path)


def flat_row(record: Mapping[str, Any]) -> dict[str, Any]:
    """One runs.csv row: nested dicts flattened to ``<field>_<name>`` (``params`` as
    ``param_<name>``), lists as JSON, counts of every intervention level and branch present."""
    rec = as_record(record)
    row: dict[str, Any] = {}
    for key, value in rec.items():
        if key in CSV_SKIP:
            continue
        if isinstance(value, Mapping):
            prefix = "param" if key == "params" else key
            for sub, v in value.items():
                row[f"{prefix}_{sub}"] = json.dumps(v, default=_json_default) if isinstance(v, (Mapping, list, tuple)) else v
        elif isinstance(value, (list, tuple)):
            row[key] = json.dumps(value, default=_json_default)
        else:
            row[key] = value
    for prefix, names in (("interventions", INTERVENTION_LEVELS), ("branches", BRANCHES)):
        found = counts(rec, prefix)
        for name in names:
            row[f"{prefix}_{name}"] = int(found.get(name, 0)) if float(found.get(name, 0)).is_integer() else found[name]
    return row


def runs_csv(records: Iterable[Any]) -> str:
    """CSV text of runs.csv: :data:`CSV_HEAD` first, every other field sorted after it."""
    rows = [flat_row(r) for r in records]
    extra = sorted({k for r in rows for k in r} - set(CSV_HEAD))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[*CSV_HEAD, *extra], extrasaction="raise", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return buf.getvalue()


def write_runs_csv(records: Iterable[Any], path: Path | str) -> Path:
    """Write :func:`runs_csv` to ``path`` (atomic)."""
    atomic_write_text(Path(path), runs_csv(records))
    return Path(path)


def load_trace(trace_dir: Path | str, record: Mapping[str, Any]) -> dict | None:
    """The trace dict of ``record`` from ``trace_dir`` (``None`` if it has none)."""
    name = record.get("trace_file")
    if not name:
        return None
    path = Path(trace_dir) / str(name)
    if not path.exists():
        return None
    payload = json.loads(path.read_text())
    return payload.get("trace", payload)


def pick_example_runs(records: Sequence[Mapping[str, Any]], experiment: str = "exp2") -> dict[str, Mapping[str, Any]]:
    """One record per architecture of ``experiment``: the one with the lowest seed that has a
    trace (same seed across architectures when possible, so the runs are comparable)."""
    by_arch: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        if r.get("experiment") == experiment and r.get("trace_file"):
            by_arch.setdefault(str(r["architecture"]), []).append(r)
    if not by_arch:
        return {}
    common = set.intersection(*({int(r["seed"]) for r in rs} for rs in by_arch.values()))
    out = {}
    for arch, rs in by_arch.items():
        pool = [r for r in rs if int(r["seed"]) in common] or rs
        out[arch] = min(pool, key=lambda r: int(r["seed"]))
    return out


def _single_float(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def write_report(out_dir: Path | str, records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any], *,
                 studies: Sequence[str] = STUDIES, plot_experiment: str = "exp2") -> dict[str, Path]:
    """Write summary.json, table.md, runs.csv and the two plots into ``out_dir``; returns the paths.

    Traces are read from ``out_dir/traces`` (written there by the campaign workers).
    """
    out = Path(out_dir)
    summary = build_summary(records, meta, studies)
    paths = {
        "summary": write_summary_json(summary, out / "summary.json"),
        "table": write_table_md(summary, out / "table.md"),
        "runs": write_runs_csv(records, out / "runs.csv"),
    }
    examples = pick_example_runs(records, plot_experiment)
    traces = {a: t for a, r in examples.items() if (t := load_trace(out / "traces", r)) is not None}
    if traces:
        paths["plot_runs"] = plot_runs(traces, out / f"{plot_experiment}_runs.png",
                                       title=f"{plot_experiment}: one run per architecture (seed "
                                             f"{', '.join(sorted({str(r['seed']) for r in examples.values()}))})",
                                       v_max_safe_mps=_single_float(meta.get("v_max_safe_mps")))
    if summary.get(plot_experiment):
        paths["plot_interventions"] = plot_interventions(summary[plot_experiment],
                                                         out / f"{plot_experiment}_interventions.png",
                                                         title=f"{plot_experiment}: safety-layer interventions")
    return paths


# ----------------------------------------------------------------------------------------------
# Campaign summary: in-envelope vs out-of-envelope, and every collision with its reproduce command.


def envelope_of(record: Mapping[str, Any]) -> str | None:
    """``"in"`` when the episode lies inside the verified envelope (ego speed ≤ v_max_safe and
    obstacle height ≥ h_req at the obstacle's distance, as the runner reports in
    ``params["in_envelope"]`` or through its terms), ``"out"`` otherwise, ``None`` if unknown."""
    params = record.get("params") if isinstance(record.get("params"), Mapping) else {}
    flat = {**{k[len("param_"):]: v for k, v in record.items() if isinstance(k, str) and k.startswith("param_")}, **params}
    flag = flat.get("in_envelope")
    if isinstance(flag, bool):
        return "in" if flag else "out"
    if isinstance(flag, str) and flag.lower() in ("true", "false"):
        return "in" if flag.lower() == "true" else "out"
    try:
        speed_ok = float(flat["ego_speed_mps"]) <= float(flat["v_max_safe_mps"])
        height_ok = float(flat["obstacle_height_m"]) >= float(flat["h_req_m"])
    except (KeyError, TypeError, ValueError):
        return None
    return "in" if speed_ok and height_ok else "out"


def campaign_summary(records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict:
    """``{"by_architecture": {arch: {"all"|"in_envelope"|"out_of_envelope"|"unknown_envelope":
    metrics}}, "collisions": [...], "in_envelope_collisions": {arch: n}, "meta": meta}``; each
    collision lists key, architecture, seed, envelope, params and the exact reproduce command."""
    from synsimplex.sim.metrics import group_metrics

    names = {"in": "in_envelope", "out": "out_of_envelope", None: "unknown_envelope"}
    by_arch: dict[str, dict[str, list]] = {}
    collisions = []
    for r in records:
        env = envelope_of(r)
        arch = str(r["architecture"])
        groups = by_arch.setdefault(arch, {})
        groups.setdefault("all", []).append(r)
        groups.setdefault(names[env], []).append(r)
        if r.get("collided") in (True, "True", "true", 1) or float(r.get("n_collisions") or 0) > 0:
            collisions.append({
                "key": r.get("key"), "architecture": arch, "seed": r.get("seed"), "envelope": names[env],
                "time_s": r.get("time_s"), "overrides": r.get("overrides", {}), "params": r.get("params", {}),
                "command": r.get("command"),
            })
    ordered = sorted(by_arch, key=lambda a: ARCHITECTURE_ORDER.index(a) if a in ARCHITECTURE_ORDER else 99)
    summary = {
        "by_architecture": {a: {g: group_metrics(rs) for g, rs in by_arch[a].items()} for a in ordered},
        "collisions": collisions,
        "in_envelope_collisions": {a: sum(1 for c in collisions if c["architecture"] == a and c["envelope"] == "in_envelope")
                                   for a in ordered},
        "meta": dict(meta),
    }
    return summary


def campaign_md(summary: Mapping[str, Any], max_commands: int | None = None) -> str:
    """Markdown text of a campaign's summary.md; ``max_commands`` (the console's) lists only the
    first so many collisions' reproduce commands and points to summary.md for the rest."""
    meta = summary.get("meta", {})
    lines = [f"# Campaign {meta.get('name', '')}".rstrip(), ""]
    if meta:
        lines += [f"_{meta.get('episodes', '?')} episodes; scenario {meta.get('scenario', '?')}; "
                  f"seed {meta.get('seed', '?')}; wall time {_fmt(meta.get('wall_s'), 1)} s_", ""]
    lines += [
        "In-envelope = ego speed ≤ v_max_safe and obstacle height ≥ h_req at its distance: there the safety "
        "layer's guarantee applies and PS / SS must never collide.",
        "",
        "| Agent | envelope | runs | collisions | CR | TC, s | RCR |",
        "|:--|:--|--:|--:|--:|--:|--:|",
    ]
    for arch, groups in summary.get("by_architecture", {}).items():
        for g in ("in_envelope", "out_of_envelope", "unknown_envelope"):
            m = groups.get(g)
            if m:
                lines.append(f"| {ARCH_LABELS.get(arch, arch)} | {g.replace('_', ' ')} | {m['runs']} | "
                             f"{m['collisions']} | {_fmt(m['CR'])} | {_fmt(m['TC'])} | {_fmt(m['RCR'])} |")
    coll = summary.get("collisions", [])
    lines += ["", f"## Collisions ({len(coll)})", ""]
    if not coll:
        lines.append("None.")
    shown = coll if max_commands is None else coll[:max_commands]
    for c in shown:
        lines.append(f"- **{ARCH_LABELS.get(c['architecture'], c['architecture'])}**, {c['envelope'].replace('_', ' ')}, "
                     f"seed {c['seed']}: `{c['command']}`")
    if len(shown) < len(coll):
        lines.append(f"- … and {len(coll) - len(shown)} more: every reproduce command is in summary.md")
    return "\n".join(lines) + "\n"


def write_campaign_report(out_dir: Path | str, records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Path]:
    """Write summary.json, summary.md and runs.csv of a campaign into ``out_dir`` (atomic)."""
    out = Path(out_dir)
    summary = campaign_summary(records, meta)
    text = json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + "\n"
    atomic_write_text(out / "summary.json", text)
    atomic_write_text(out / "summary.md", campaign_md(summary))
    write_runs_csv(records, out / "runs.csv")
    return {"summary": out / "summary.json", "summary_md": out / "summary.md", "runs": out / "runs.csv"}


STUDY_META_KEYS = ("command", "runs", "seed", "episodes", "jobs", "wall_s")


def study_meta_footer(meta: Mapping[str, Any]) -> list[str]:
    """The italic run-facts line closing a study's table.md (empty when there is no meta)."""
    facts = [f"{k}: {meta[k]}" for k in STUDY_META_KEYS if k in meta]
    return ["", "_" + "; ".join(facts) + "_"] if meta else []


def write_study_report(out_dir: Path | str, records: Sequence[Mapping[str, Any]], summary: Mapping[str, Any],
                       table_text: str) -> dict[str, Path]:
    """Write a study's summary.json, runs.csv and table.md into ``out_dir`` (each atomic)."""
    out = Path(out_dir)
    paths = {"summary": write_summary_json(summary, out / "summary.json"),
             "runs": write_runs_csv(records, out / "runs.csv")}
    atomic_write_text(out / "table.md", table_text)
    paths["table"] = out / "table.md"
    return paths
