"""Classification (paper Definition 2) and the admissibility gate on everything the monitor reads:
proposed M2S sources (Theorem 2 admissible, Theorem 4 inadmissible, §Downstream Functions rejected)
and the monitor's ordinary inputs (Theorem 4's argument applied to a shared faultable input;
Assumption 7). docs/faultgraph.md "Classes and verdicts".

Verdicts are structural: they do not depend on the probabilities. Their reasons state the risks
computed for the witness's evidence, so a reader sees what the dependence costs with the file's f.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import networkx as nx

from synsimplex.core.faultgraph.risk import risks_of
from synsimplex.core.faultgraph.schema import GraphStructure, format_path
from synsimplex.core.faultgraph.values import M2SVerdict, MonitorInputVerdict, NodeClass, RiskEstimate


def classify(s: GraphStructure) -> dict[str, NodeClass]:
    """Class of every node relative to D_M (Definition 2), plus "covered" and "monitor"."""
    up = nx.ancestors(s.dag, s.covered)
    down = nx.descendants(s.dag, s.covered)
    classes: dict[str, NodeClass] = {}
    for n in s.intrinsic:
        if n == s.covered:
            classes[n] = "covered"
        elif n == s.monitor:
            classes[n] = "monitor"
        elif n in up:
            classes[n] = "upstream"
        elif n in down:
            classes[n] = "downstream"
        else:
            classes[n] = "independent"
    return classes


def ss_sources(s: GraphStructure, classes: Mapping[str, NodeClass]) -> tuple[str, ...]:
    """M2S sources whose edges enter the SS propagation graph (downstream ones would close a cycle)."""
    return tuple(src for src in s.m2s if classes[src] != "downstream")


def _pair_to_sink(s: GraphStructure) -> list[str]:
    """Path D_M ⇝ sink without D_M (empty when D_M is the sink)."""
    return nx.shortest_path(s.dag, s.covered, s.sink)[1:]


def _risks(s: GraphStructure, sources: Sequence[str], evidence: Mapping[str, int]) -> dict[str, RiskEstimate]:
    # a reason only needs a figure, not an interval: exact where cheap, else 20 000 common samples
    return risks_of(s, sources, dict(evidence), method="auto", samples=20_000, seed=0)


def _fmt(r: RiskEstimate) -> str:
    return f"{r.p:.4g}" if r.method == "exact" else f"≈{r.p:.4g}"


def _ss_versus_ps(s: GraphStructure, src: str, evidence: Mapping[str, int]) -> str:
    """'P(sink=1 | do(...)) = x under SS (using only src) against y under PS' for a reason text."""
    r = _risks(s, (src,), evidence)
    ev = ", ".join(f"{k}={v}" for k, v in evidence.items())
    text = f"P({s.sink}=1 | do({ev})) = {_fmt(r['ss'])} under SS using {src!r} against {_fmt(r['ps'])} under PS"
    if r["ss"].p <= r["ps"].p:
        text += " (equal with these f, but the dependence is structural: the model cannot certify that it stays inactive)"
    return text


def _common_cause(s: GraphStructure, src: str, classes: Mapping[str, NodeClass], common: list[str]) -> M2SVerdict:
    # Theorem 4's argument applied to the shared input E: E ⇝ D_M and E ⇝ src → D_S
    g, cov, mon = s.dag, s.covered, s.monitor
    e = min(common, key=lambda n: (len(nx.shortest_path(g, n, src)), n))
    witness = (*nx.shortest_path(g, e, src), mon, *_pair_to_sink(s))
    return M2SVerdict(
        src, classes[src], "inadmissible", "inadmissible", "Theorem 4 (common upstream cause)",
        f"independent of {cov!r} by Definition 2, but it shares the upstream input(s) {common} with {cov!r}: a "
        f"fault in {e!r} can corrupt both {cov!r} and {mon!r} ({format_path(witness)}); "
        f"{_ss_versus_ps(s, src, {cov: 1, e: 1})}. List {e!r} under assumed_fault_free if it is a sensor "
        f"covered by the 'No Sensor Failure' assumption.",
        witness, s.m2s_f[src],
    )


def _independent(s: GraphStructure, src: str, shared: list[str]) -> M2SVerdict:
    cov = s.covered
    r = _risks(s, (src,), {src: 0, cov: 1})
    note = ""
    if shared:
        note = f" It shares the input(s) {shared} with {cov!r}, assumed fault-free (assumed_fault_free; paper 'No Sensor Failure')."
    return M2SVerdict(
        src, "independent", "admissible", "admissible", "Theorem 2",
        f"independent of {cov!r} (no directed path either way): with {src}=0, {cov}=1 the computed "
        f"P({s.sink}=1) is {_fmt(r['ss'])} under SS, as under PS ({_fmt(r['ps'])}).{note}",
        (), s.m2s_f[src],
    )


def _upstream(s: GraphStructure, src: str) -> M2SVerdict:
    g, cov, mon = s.dag, s.covered, s.monitor
    up_path = nx.shortest_path(g, src, cov)
    witness = (src, mon, *_pair_to_sink(s))
    return M2SVerdict(
        src, "upstream", "inadmissible", "inadmissible", "Theorem 4",
        f"upstream of {cov!r} ({format_path(up_path)}): a fault in {src!r} can corrupt both {cov!r} and {mon!r} "
        f"and reach {s.sink!r} along {format_path(witness)}; {_ss_versus_ps(s, src, {cov: 1, src: 1})}.",
        witness, s.m2s_f[src],
    )


def _downstream(s: GraphStructure, src: str) -> M2SVerdict:
    cov, mon = s.covered, s.monitor
    down_path = nx.shortest_path(s.dag, cov, src)
    cycle = (src, mon, *down_path[1:])
    return M2SVerdict(
        src, "downstream", "inadmissible", "rejected", "Assumption 6 (§Downstream Functions)",
        f"downstream of {cov!r} ({format_path(down_path)}): the edge {src} -> {mon} would close the cycle "
        f"{format_path(cycle)} through the Simplex pair; outside the acyclic single-cycle model, rejected.",
        cycle, s.m2s_f[src],
    )


def _self_cover(s: GraphStructure, src: str) -> M2SVerdict:
    witness = (src, s.monitor, *_pair_to_sink(s))
    return M2SVerdict(
        src, "covered", "inadmissible", "inadmissible", "Simplex pair (common mode)",
        f"{src!r} is the covered node: its faults would reach its own monitor, so the pair fails with it "
        f"({format_path(witness)}); {_ss_versus_ps(s, src, {src: 1})}.",
        witness, s.m2s_f[src],
    )


def m2s_verdicts(s: GraphStructure, classes: Mapping[str, NodeClass]) -> dict[str, M2SVerdict]:
    """The verdict on each proposed M2S source, in the order of ``m2s``."""
    out: dict[str, M2SVerdict] = {}
    for src in s.m2s:
        cls_ = classes[src]
        shared_all = nx.ancestors(s.dag, src) & nx.ancestors(s.dag, s.covered)
        common = sorted(shared_all - s.fault_free)
        if cls_ == "independent" and common:
            out[src] = _common_cause(s, src, classes, common)
        elif cls_ == "independent":
            out[src] = _independent(s, src, sorted(shared_all))
        elif cls_ == "upstream":
            out[src] = _upstream(s, src)
        elif cls_ == "downstream":
            out[src] = _downstream(s, src)
        else:
            out[src] = _self_cover(s, src)
    return out


def shared_faultable_inputs(s: GraphStructure, source: str) -> list[str]:
    """Faultable nodes (not declared ``assumed_fault_free``) that reach both the monitor through
    ``source`` and D_M: ``source`` itself when it is upstream of D_M, and their common ancestors."""
    up_of_cov = nx.ancestors(s.dag, s.covered)
    candidates = (nx.ancestors(s.dag, source) | {source}) & up_of_cov
    return sorted(candidates - s.fault_free)


def monitor_input_verdicts(s: GraphStructure, classes: Mapping[str, NodeClass]) -> dict[str, MonitorInputVerdict]:
    """The gate on every ordinary monitor input of the file (edge ``source → D_S``).

    Perception Simplex's guarantee P(sink=1 | D_M=1, only D_M's faults) = 0 needs a monitor whose
    inputs cannot fail together with D_M (Assumption 7). An input that is upstream of D_M, or shares
    a faultable ancestor E with it, opens E ⇝ source → D_S ⇝ sink exactly as an upstream M2S edge
    does (Theorem 4's argument), whether it is listed under ``edges`` or under ``m2s``. Admissible
    only when every such shared input is declared ``assumed_fault_free``.
    """
    out: dict[str, MonitorInputVerdict] = {}
    sources = ss_sources(s, classes)
    for src in sorted(s.dag.predecessors(s.monitor)):
        common = shared_faultable_inputs(s, src)
        if not common:
            free = sorted(((nx.ancestors(s.dag, src) | {src}) & nx.ancestors(s.dag, s.covered)) & s.fault_free)
            note = f", except {free}, declared assumed_fault_free" if free else ""
            out[src] = MonitorInputVerdict(
                src, "admissible", (),
                f"monitor input {src} -> {s.monitor} shares no faultable input with {s.covered!r}{note}.", (),
            )
            continue
        e = min(common, key=lambda n: (len(nx.shortest_path(s.dag, n, src)), n))
        witness = (*nx.shortest_path(s.dag, e, src), s.monitor, *_pair_to_sink(s))
        evidence = {s.covered: 1, e: 1}
        r = risks_of(s, sources, evidence, method="auto", samples=20_000, seed=0)
        ev = ", ".join(f"{k}={v}" for k, v in evidence.items())
        figure = f"with do({ev}) the computed P({s.sink}=1) under PS itself is {_fmt(r['ps'])}"
        if r["ps"].p > 0.0:
            figure += ", where the Perception Simplex guarantee needs 0"
        else:
            figure += " with these f, but the dependence is structural: the model cannot certify that it stays inactive"
        out[src] = MonitorInputVerdict(
            src, "inadmissible", tuple(common),
            f"monitor input {src} -> {s.monitor} shares the faultable input(s) {common} with {s.covered!r}: a fault "
            f"in {e!r} can corrupt both {s.covered!r} and {s.monitor!r} ({format_path(witness)}); {figure} "
            f"(Theorem 4's argument). List {e!r} under assumed_fault_free if it is a sensor covered by the "
            f"'No Sensor Failure' assumption.",
            witness,
        )
    return out


def evidence_warnings(s: GraphStructure, evidence: Mapping[str, int], risk: Mapping[str, RiskEstimate]) -> list[str]:
    """Warn when the evidence makes a node declared ``assumed_fault_free`` faulty: the verdicts rest
    on that assumption, so under this evidence SS may exceed PS."""
    out: list[str] = []
    for n in sorted(k for k, v in evidence.items() if v == 1 and k in s.fault_free):
        ps, ss = risk["ps"], risk["ss"]
        cmp = "exceeds" if ss.p > ps.p else "does not exceed"
        out.append(
            f"evidence {n}=1 contradicts assumed_fault_free: the admissibility verdicts assume {n!r} cannot fail, so "
            f"they do not cover this evidence; here SS ({_fmt(ss)}) {cmp} PS ({_fmt(ps)})."
        )
    return out
