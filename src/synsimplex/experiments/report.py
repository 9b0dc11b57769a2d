"""Result writers of the paper run and of campaigns (DESIGN.md "Closed loop and experiments",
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
* :func:`write_gif` — an animation of rendered frames.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from synsimplex.experiments.campaign import _json_default, atomic_write_text, publish
from synsimplex.sim.metrics import ARCHITECTURE_ORDER, BRANCHES, INTERVENTION_LEVELS, as_record, counts, summarize

#: Study keys of summary.json, in report order.
STUDIES: tuple[str, ...] = ("exp1", "exp2", "s2m")

ARCH_LABELS: dict[str, str] = {
    "ml": "ML",
    "ps": "PS",
    "ss-m2s": "SS(M2S)",
    "ss-s2m": "SS(S2M)",
    "ss": "SS(M2S+S2M)",
}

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
    archs = _archs({"exp1": exp1, "exp2": exp2}, architectures)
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
    s2m = summary.get("s2m", {})
    if s2m:
        lines += [
            "",
            "## S2M planner study",
            "",
            "In-lane obstacle missed by the ML layer, with a planner that can replan early under the "
            "safety layer's guardrails (paper §Results, S2M in nuPlan: RCR 74 %, 29/39).",
            "",
            "| Agent | CR | TC, s | RCR | completed / runs |",
            "|:--|--:|--:|--:|--:|",
        ]
        for arch in _archs({"s2m": s2m}, architectures):
            g = s2m.get(arch)
            if g:
                lines.append(f"| {ARCH_LABELS.get(arch, arch)} | {_fmt(g['CR'])} | {_fmt(g['TC'])} | "
                             f"{_fmt(g['RCR'])} | {g.get('completed', round(g['RCR'] * g['runs']))}/{g['runs']} |")
    if exp2:
        lines += [
            "",
            "## Exp 2 safety-layer interventions (mean per run)",
            "",
            "| Agent | " + " | ".join(INTERVENTION_LEVELS) + " | " + " | ".join(BRANCHES) + " |",
            "|:--|" + "--:|" * (len(INTERVENTION_LEVELS) + len(BRANCHES)),
        ]
        for arch in _archs({"exp2": exp2}, architectures):
            g = exp2.get(arch)
            if g:
                iv, br = g.get("interventions", {}), g.get("branches", {})
                lines.append(f"| {ARCH_LABELS.get(arch, arch)} | "
                             + " | ".join(_fmt(iv.get(k, 0.0), 1) for k in INTERVENTION_LEVELS) + " | "
                             + " | ".join(_fmt(br.get(k, 0.0), 1) for k in BRANCHES) + " |")
    meta = summary.get("meta", {})
    if meta:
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
        if facts:
            lines += ["", "_" + "; ".join(facts) + "_"]
    return "\n".join(lines) + "\n"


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


# ----------------------------------------------------------------------------------------------
# Plots (matplotlib, Agg backend: no display needed).


def _atomic_savefig(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


#: Trace keys tried, in order, for time (s), ego speed (m/s) and distance to the obstacle (m).
#: (sim/runner.py TRACE_FIELDS: ``t``, ``speed``, ``distance_to_obstacle``, ``speed_cap``.)
TIME_KEYS = ("t", "t_s", "time_s")
SPEED_KEYS = ("speed", "speed_mps", "ego_speed_mps")
DISTANCE_KEYS = ("distance_to_obstacle", "obstacle_distance_m", "distance_m")
LEVEL_KEYS = ("level",)


def _series(trace: Mapping[str, Sequence], keys: Sequence[str]) -> list | None:
    for k in keys:
        if k in trace and trace[k] is not None and len(trace[k]):
            return list(trace[k])
    return None


def plot_runs(traces: Mapping[str, Mapping[str, Sequence]], path: Path | str, *, title: str = "Exp 2: one run per architecture",
              v_max_safe_mps: float | None = None) -> Path:
    """Speed (m/s) and distance to the obstacle (m) over time (s) of one run per architecture on
    one figure (paper Fig. "Example run from Exp. 2"). ``traces`` maps architecture → trace dict."""
    plt = _pyplot()
    fig, (ax_v, ax_d) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for arch in sorted(traces, key=lambda a: ARCHITECTURE_ORDER.index(a) if a in ARCHITECTURE_ORDER else 99):
        tr = traces[arch]
        t = _series(tr, TIME_KEYS)
        if t is None:
            raise ValueError(f"trace of {arch!r} has no time series (one of {', '.join(TIME_KEYS)})")
        label = ARCH_LABELS.get(arch, arch)
        v = _series(tr, SPEED_KEYS)
        if v is not None:
            ax_v.plot(t[: len(v)], v, label=label)
        d = _series(tr, DISTANCE_KEYS)
        if d is not None:
            ax_d.plot(t[: len(d)], [math.nan if x is None else x for x in d], label=label)
        lv = _series(tr, LEVEL_KEYS)
        if lv is not None and v is not None:  # mark the ticks where the safety layer intervened
            for level, marker in (("throttle_release", "o"), ("brake", "x")):
                idx = [i for i, x in enumerate(lv[: len(v)]) if x == level]
                if idx:
                    ax_v.scatter([t[i] for i in idx], [v[i] for i in idx], marker=marker, s=12,
                                 color=ax_v.lines[-1].get_color(), zorder=3)
    if v_max_safe_mps is not None and math.isfinite(v_max_safe_mps):
        ax_v.axhline(v_max_safe_mps, color="k", ls="--", lw=1, label="v_max_safe")
    ax_v.set_ylabel("ego speed, m/s  (o throttle release, x brake)")
    ax_d.set_ylabel("distance to obstacle, m")
    ax_d.set_xlabel("time, s")
    ax_v.set_title(title)
    for ax in (ax_v, ax_d):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    try:
        return _atomic_savefig(fig, Path(path))
    finally:
        plt.close(fig)


def plot_interventions(groups: Mapping[str, Mapping[str, Any]], path: Path | str, *,
                       title: str = "Exp 2: safety-layer interventions") -> Path:
    """Grouped bars per architecture of one study (paper Fig. "Analysis of safety layer
    interventions in Exp. 2"): left, the share of runs in which each intervention level
    (throttle release, brake, speed cap) occurred; right, the mean control ticks per run at each
    level. ``groups`` = ``summary["exp2"]``."""
    plt = _pyplot()
    levels = [lv for lv in INTERVENTION_LEVELS if lv != "none"]
    archs = [a for a in _archs({"g": groups}, ARCHITECTURE_ORDER) if a in groups]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / max(1, len(levels))
    for ax, field, ylabel in ((axes[0], "occurred", "share of runs with the level"),
                              (axes[1], "interventions", "mean control ticks per run")):
        for j, level in enumerate(levels):
            xs = [i + (j - (len(levels) - 1) / 2) * width for i in range(len(archs))]
            ys = [groups[a].get(field, {}).get(level, 0.0) for a in archs]
            ax.bar(xs, ys, width=width, label=level.replace("_", " "))
        ax.set_xticks(range(len(archs)), [ARCH_LABELS.get(a, a) for a in archs], fontsize=8)
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 1.05)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    try:
        return _atomic_savefig(fig, Path(path))
    finally:
        plt.close(fig)


def write_gif(frames: Sequence[Any], path: Path | str, *, fps: float = 10.0) -> Path:
    """Write RGB frames ((H, W, 3) uint8 arrays, e.g. highway-env renders) as a looping GIF (atomic)."""
    import imageio.v2 as imageio
    import numpy as np

    if not frames:
        raise ValueError("write_gif: no frames to write (run the episode with render=True)")
    arrays = [np.asarray(f) for f in frames]
    for i, a in enumerate(arrays):
        if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[:2] != arrays[0].shape[:2]:
            raise ValueError(f"write_gif: frame {i} has shape {a.shape}, expected {arrays[0].shape[:2] + (3,)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        imageio.mimsave(tmp, [a[..., :3].astype(np.uint8) for a in arrays], format="GIF",
                        duration=1000.0 / fps, loop=0)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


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


def campaign_md(summary: Mapping[str, Any]) -> str:
    """Markdown text of a campaign's summary.md."""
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
    for c in coll:
        lines.append(f"- **{ARCH_LABELS.get(c['architecture'], c['architecture'])}**, {c['envelope'].replace('_', ' ')}, "
                     f"seed {c['seed']}: `{c['command']}`")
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
