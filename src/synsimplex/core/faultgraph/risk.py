"""System-level risk P(sink faulty | do(evidence)) per architecture: exact by reduction, factoring
and enumeration, or Monte Carlo with a Wilson interval (docs/faultgraph.md "How the risk is
computed"; the ordering PS ≤ SS ≤ ML is paper Theorem 3, Comparative Risk Bounds).

:func:`risks_of` estimates the three architectures together: when any of them needs Monte Carlo,
all are sampled from common random numbers, so the printed figures keep PS ≤ SS ≤ ML.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from synsimplex.core.faultgraph import circuit as kernels
from synsimplex.core.faultgraph.circuit import _BudgetExceeded, _Circuit, _wilson
from synsimplex.core.faultgraph.compile import compile_circuit
from synsimplex.core.faultgraph.schema import GraphStructure
from synsimplex.core.faultgraph.values import ARCHITECTURES, Architecture, GraphError, Method, RiskEstimate
from synsimplex.validation import BOOL_TYPES, is_integer


def check_evidence(s: GraphStructure, evidence: Mapping[str, Any] | None) -> dict[str, int]:
    """Validate evidence ``{node: 0|1}`` (booleans accepted); returns a clean copy."""
    if evidence is None:
        return {}
    if not isinstance(evidence, Mapping):
        raise GraphError(f"evidence must be a mapping node -> 0|1, got {evidence!r}")
    out: dict[str, int] = {}
    for node, value in evidence.items():
        if not isinstance(node, str) or node not in s.intrinsic:
            raise GraphError(f"evidence names unknown node {node!r} (nodes: {', '.join(s.intrinsic)})")
        if isinstance(value, BOOL_TYPES):
            out[node] = int(bool(value))
        elif is_integer(value) and int(value) in (0, 1):
            out[node] = int(value)
        else:
            raise GraphError(f"evidence[{node!r}] must be 0 or 1, got {value!r}")
    return out


def _check_method(method: Any) -> None:
    if method not in ("auto", "exact", "mc"):
        raise GraphError(f"method must be 'auto', 'exact' or 'mc', got {method!r}")


def _check_sampling(samples: Any, confidence: Any) -> None:
    if not is_integer(samples) or samples < 1:
        raise GraphError(f"samples must be a positive integer, got {samples!r}")
    if not (isinstance(confidence, float) and 0.0 < confidence < 1.0):
        raise GraphError(f"confidence must be a float in (0, 1), got {confidence!r}")


def _closed(architecture: Architecture, circuit: _Circuit) -> RiskEstimate | None:
    """The exact estimate when no random event is left (constant, or collapsed by the reduction)."""
    if circuit.sink_const is None and circuit.sink_prob is None:
        return None
    p = float(circuit.sink_const) if circuit.sink_const is not None else float(circuit.sink_prob)  # type: ignore[arg-type]
    return RiskEstimate(architecture, p, "exact", p, p, 1.0, None, 0)


def _try_exact(architecture: Architecture, circuit: _Circuit, method: Method, max_exact_events: int) -> RiskEstimate | None:
    """Exact inference within the work budget of ``method``; ``None`` when ``auto`` must fall back
    to Monte Carlo (``exact`` raises instead)."""
    limit = max_exact_events if method == "exact" else min(max_exact_events, kernels.AUTO_EXACT_EVENT_LIMIT)
    try:
        p = kernels._exact(circuit, limit)
    except _BudgetExceeded:
        if method == "exact":
            raise GraphError(
                f"exact inference over {circuit.n_events} random events needs more than 2^{limit} assignment "
                f"evaluations; use method='mc' (CLI: --samples N)"
            ) from None
        return None
    return RiskEstimate(architecture, p, "exact", p, p, 1.0, None, circuit.n_events)


def _sampled(architecture: Architecture, hits: int, samples: int, confidence: float, n_events: int) -> RiskEstimate:
    lo, hi = _wilson(hits, samples, confidence)
    return RiskEstimate(architecture, hits / samples, "monte-carlo", lo, hi, confidence, samples, n_events)


def risk_of(
    s: GraphStructure,
    ss_sources: Sequence[str],
    evidence: Mapping[str, int],
    architecture: Architecture,
    *,
    method: Method = "auto",
    samples: int = kernels.DEFAULT_SAMPLES,
    seed: int | None = 0,
    confidence: float = 0.95,
    max_exact_events: int = kernels.MAX_EXACT_EVENTS,
) -> RiskEstimate:
    """P(sink faulty | do(evidence)) under one architecture (see ``AutonomyGraph.risk``)."""
    _check_method(method)
    circuit = compile_circuit(s, architecture, evidence, ss_sources)
    closed = _closed(architecture, circuit)
    if closed is not None:
        return closed
    if method != "mc":
        exact = _try_exact(architecture, circuit, method, max_exact_events)
        if exact is not None:
            return exact
    _check_sampling(samples, confidence)
    hits = kernels._monte_carlo(circuit, int(samples), np.random.default_rng(seed))
    return _sampled(architecture, hits, int(samples), confidence, circuit.n_events)


def risks_of(
    s: GraphStructure,
    ss_sources: Sequence[str],
    evidence: Mapping[str, int],
    *,
    method: Method = "auto",
    samples: int = kernels.DEFAULT_SAMPLES,
    seed: int | None = 0,
    confidence: float = 0.95,
    max_exact_events: int = kernels.MAX_EXACT_EVENTS,
) -> dict[str, RiskEstimate]:
    """:func:`risk_of` for ``ml``, ``ps`` and ``ss`` together. Exact where every architecture can be
    computed exactly; otherwise every architecture whose sink is not constant is estimated by
    Monte Carlo from the same samples of the raw events (common random numbers), so that
    PS ≤ SS ≤ ML (paper Theorem 3) holds in the printed estimates, not only in expectation."""
    _check_method(method)
    reduced = {a: compile_circuit(s, a, evidence, ss_sources) for a in ARCHITECTURES}
    out: dict[str, RiskEstimate] = {}
    for a, c in reduced.items():
        estimate = _closed(a, c)
        if estimate is None and method != "mc":
            estimate = _try_exact(a, c, method, max_exact_events)
        if estimate is not None:
            out[a] = estimate
    if len(out) == len(ARCHITECTURES):
        return out
    _check_sampling(samples, confidence)
    raw = {a: compile_circuit(s, a, evidence, ss_sources, reduce=False) for a in ARCHITECTURES}
    sampled = [a for a in ARCHITECTURES if raw[a].sink_const is None]
    hits = kernels._monte_carlo_common([raw[a] for a in sampled], int(samples), np.random.default_rng(seed))
    for a, h in zip(sampled, hits):
        out[a] = _sampled(a, h, int(samples), confidence, reduced[a].n_events)
    return {a: out[a] for a in ARCHITECTURES}
