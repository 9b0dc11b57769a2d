"""The compiled propagation circuit and its inference kernels: series/parallel reduction,
factoring, enumeration, Monte Carlo, the Wilson interval (docs/faultgraph.md "How the risk is
computed"). Pure functions of a :class:`_Circuit`; nothing here knows about graphs or files.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

#: ``method="auto"`` computes exactly while the work stays within 2^24 assignment evaluations
#: (what plain enumeration of 24 events costs, ≈ 0.5 s), else switches to Monte Carlo.
AUTO_EXACT_EVENT_LIMIT = 24
#: ``method="exact"`` refuses work beyond 2^28 assignment evaluations (≈ 270 M; ≈ 5 s).
MAX_EXACT_EVENTS = 28
_LEAF_EVENTS = 14  # factoring stops and enumerates once this few events are left
#: default Monte Carlo sample count.
DEFAULT_SAMPLES = 200_000

_BLOCK_BITS = 20  # one numpy block enumerates 2^20 assignments of the "low" events


class Term(NamedTuple):
    """One term of an OR slot: (slot ``parent`` AND event ``event``); -1 = absent (constant 1)."""

    parent: int
    event: int


class Op(NamedTuple):
    """One slot of a circuit: ``kind`` ``"or"`` over :class:`Term` s, or ``"and"`` of two slots."""

    kind: str
    payload: tuple[Any, ...]


@dataclass(frozen=True)
class _Circuit:
    """Node faults as Boolean functions of the independent random events that matter.

    ``ops`` are evaluated in order; each writes one slot: ``("or", terms)`` with terms
    ``(parent_slot | -1, event | -1)`` meaning (parent AND event), or ``("and", (a, b))``.
    ``sink_const`` is the sink's value when it does not depend on any event; ``sink_prob`` its
    exact probability when the reduction (:func:`_reduce`) collapsed the whole circuit.
    """

    probs: np.ndarray
    labels: tuple[str, ...]
    ops: tuple[tuple[str, tuple[Any, ...]], ...]
    sink_slot: int
    sink_const: bool | None
    sink_prob: float | None = None

    @property
    def n_events(self) -> int:
        return int(self.probs.size)

    def evaluate(self, bits: Sequence[Any]) -> Any:
        """Sink value for event values ``bits[j]`` (arrays or scalars of bool, broadcastable)."""
        slots: list[Any] = [None] * len(self.ops)
        for i, (kind, payload) in enumerate(self.ops):
            if kind == "and":
                a, b = payload
                slots[i] = slots[a] & slots[b]
                continue
            acc = None
            for parent, event in payload:
                if parent >= 0 and event >= 0:
                    term = slots[parent] & bits[event]
                elif parent >= 0:
                    term = slots[parent]
                else:
                    term = bits[event]
                acc = term if acc is None else (acc | term)
            slots[i] = acc
        return slots[self.sink_slot]


def _fanout(circuit: _Circuit) -> list[int]:
    """How many terms read each slot."""
    fanout = [0] * len(circuit.ops)
    for kind, payload in circuit.ops:
        for parent in (payload if kind == "and" else [p for p, _e in payload]):
            if parent >= 0:
                fanout[parent] += 1
    return fanout


def _reduce(circuit: _Circuit) -> _Circuit:
    """Series/parallel reduction: collapse every sub-circuit that is a single independent Bernoulli.

    A slot is *pure* when it is an OR of terms whose events are used nowhere else: pure events,
    or (pure parent used only by this term) AND event — then its value is one Bernoulli with
    q = 1 − Π(1 − q_term), q_term = q_parent · f. An AND of two pure slots used only there is
    pure with q_a · q_b. A pure slot used by several terms becomes one shared event. Only
    reconvergent structure (a slot whose value several paths share) is left for enumeration, so
    tree-shaped stacks need no enumeration at all. Exact: it only regroups independent events.
    """
    if circuit.sink_const is not None:
        return circuit
    red = _Reduction(circuit)
    for i, (kind, payload) in enumerate(circuit.ops):
        if kind == "and":
            red.add_and(i, payload)
        else:
            red.add_or(i, payload)
    sink = circuit.sink_slot
    if sink in red.pure:
        return _Circuit(np.zeros(0), (), (), -1, None, min(1.0, max(0.0, red.pure[sink][0])))
    return _Circuit(np.asarray(red.probs, dtype=float), tuple(red.labels), tuple(red.ops), red.new_slot[sink], None)


class _Reduction:
    """The reduced circuit as :func:`_reduce` builds it, slot by slot (old slots in order)."""

    def __init__(self, circuit: _Circuit) -> None:
        self.fanout = _fanout(circuit)
        self.old_probs, self.old_labels = circuit.probs, circuit.labels
        self.pure: dict[int, tuple[float, str]] = {}  # old slot -> (q, label), not materialized
        self.new_slot: dict[int, int] = {}  # old slot -> slot in the reduced circuit
        self.ops: list[tuple[str, tuple[Any, ...]]] = []
        self.probs: list[float] = []
        self.labels: list[str] = []

    def new_event(self, q: float, label: str) -> int:
        self.probs.append(q)
        self.labels.append(label)
        return len(self.probs) - 1

    def materialize(self, old: int) -> int:
        if old not in self.new_slot:  # a pure slot used several times: one shared event
            q, label = self.pure[old]
            self.ops.append(("or", ((-1, self.new_event(q, label)),)))
            self.new_slot[old] = len(self.ops) - 1
        return self.new_slot[old]

    def slot_of(self, old: int) -> int:
        return self.materialize(old) if old in self.pure else self.new_slot[old]

    def add_and(self, i: int, payload: tuple[Any, ...]) -> None:
        """An AND of two pure slots used only here is pure (q_a · q_b); otherwise an AND op."""
        a, b = payload
        pure, fanout = self.pure, self.fanout
        if a in pure and b in pure and fanout[a] == 1 and fanout[b] == 1:
            pure[i] = (pure[a][0] * pure[b][0], f"({pure[a][1]} & {pure[b][1]})")
            return
        self.ops.append(("and", (self.slot_of(a), self.slot_of(b))))
        self.new_slot[i] = len(self.ops) - 1

    def add_or(self, i: int, payload: tuple[Any, ...]) -> None:
        """An OR: its pure terms merge into one Bernoulli q = 1 − Π(1 − q_term); pure if all are."""
        merged: list[tuple[float, str]] = []
        kept: list[tuple[int, int]] = []
        for parent, event in payload:
            q_edge = float(self.old_probs[event]) if event >= 0 else 1.0
            l_edge = self.old_labels[event] if event >= 0 else ""
            if parent < 0:
                merged.append((q_edge, l_edge))
            elif parent in self.pure and self.fanout[parent] == 1:
                q_par, l_par = self.pure[parent]
                merged.append((q_par * q_edge, f"({l_par} & {l_edge})" if l_edge else l_par))
            else:
                src = self.slot_of(parent)
                kept.append((src, self.new_event(q_edge, l_edge) if event >= 0 else -1))
        q_or = 1.0 - math.prod(1.0 - q for q, _l in merged) if merged else 0.0
        l_or = " | ".join(l for _q, l in merged)
        if not kept:
            self.pure[i] = (q_or, l_or if len(merged) == 1 else f"({l_or})")
            return
        terms = list(kept)
        if merged:
            terms.append((-1, self.new_event(q_or, l_or)))
        self.ops.append(("or", tuple(terms)))
        self.new_slot[i] = len(self.ops) - 1


def _condition(circuit: _Circuit, event: int, value: bool) -> _Circuit:
    """The circuit with one event fixed: constant folding, dead-slot removal, event renumbering,
    then :func:`_reduce` again (the pivot step of factoring)."""
    const: dict[int, bool] = {}
    alias: dict[int, int] = {}
    kept: dict[int, tuple[str, tuple[Any, ...]]] = {}

    def resolve(x: int) -> int:
        while x in alias:
            x = alias[x]
        return x

    for i, (kind, payload) in enumerate(circuit.ops):
        if kind == "and":
            a, b = resolve(payload[0]), resolve(payload[1])
            ca, cb = const.get(a), const.get(b)
            if ca is False or cb is False:
                const[i] = False
            elif ca is True and cb is True:
                const[i] = True
            elif ca is True:
                alias[i] = b
            elif cb is True:
                alias[i] = a
            else:
                kept[i] = ("and", (a, b))
            continue
        terms: list[tuple[int, int]] = []
        one = False
        for parent, ev in payload:
            if ev == event:
                if not value:
                    continue
                ev = -1
            if parent >= 0:
                parent = resolve(parent)
                pv = const.get(parent)
                if pv is False:
                    continue
                if pv is True:
                    parent = -1
            if parent < 0 and ev < 0:
                one = True
                break
            terms.append((parent, ev))
        if one:
            const[i] = True
        elif not terms:
            const[i] = False
        elif len(terms) == 1 and terms[0][1] < 0:
            alias[i] = terms[0][0]
        else:
            kept[i] = ("or", tuple(terms))
    sink = resolve(circuit.sink_slot)
    if sink in const:
        return _Circuit(np.zeros(0), (), (), -1, const[sink])
    return _reduce(_compact(circuit, kept, sink))


def _compact(circuit: _Circuit, kept: dict[int, tuple[str, tuple[Any, ...]]], sink: int) -> _Circuit:
    """The slots the sink still depends on, renumbered (slots and events), as a new circuit."""
    live: set[int] = set()
    stack = [sink]
    while stack:
        i = stack.pop()
        if i in live:
            continue
        live.add(i)
        kind, payload = kept[i]
        stack.extend(payload if kind == "and" else [p for p, _e in payload if p >= 0])
    slot_of: dict[int, int] = {}
    event_of: dict[int, int] = {}
    ops: list[tuple[str, tuple[Any, ...]]] = []
    for i in sorted(live):
        kind, payload = kept[i]
        if kind == "and":
            ops.append(("and", (slot_of[payload[0]], slot_of[payload[1]])))
        else:
            ops.append(("or", tuple(
                (slot_of[p] if p >= 0 else -1, event_of.setdefault(e, len(event_of)) if e >= 0 else -1)
                for p, e in payload
            )))
        slot_of[i] = len(ops) - 1
    order = sorted(event_of, key=event_of.__getitem__)
    probs = circuit.probs[order] if order else np.zeros(0)
    labels = tuple(circuit.labels[e] for e in order)
    return _Circuit(np.asarray(probs, dtype=float), labels, tuple(ops), slot_of[sink], None)


class _BudgetExceeded(Exception):
    pass


def _pivot(circuit: _Circuit) -> int:
    """The event to condition on: preferably a lone event of a widely shared slot (fixing it to 1
    makes that slot constant for all its users)."""
    fanout = _fanout(circuit)
    best, best_score = 0, -1.0
    for i, (kind, payload) in enumerate(circuit.ops):
        if kind != "or":
            continue
        for parent, ev in payload:
            if ev >= 0:
                score = 2.0 * fanout[i] + (1.0 if parent < 0 else 0.0) + (1.0 if len(payload) == 1 else 0.0)
                if score > best_score:
                    best, best_score = ev, score
    return best


def _exact(circuit: _Circuit, max_log2_work: int) -> float:
    """Exact P(sink): factoring (condition on a pivot event, reduce again) down to small circuits,
    which are enumerated. Never costs more than plain enumeration of all events; raises
    :class:`_BudgetExceeded` past 2^max_log2_work assignment evaluations."""
    budget = [float(2**max_log2_work)]

    def spend(amount: float) -> None:
        budget[0] -= amount
        if budget[0] < 0:
            raise _BudgetExceeded

    def solve(c: _Circuit) -> float:
        if c.sink_const is not None:
            return float(c.sink_const)
        if c.sink_prob is not None:
            return c.sink_prob
        k = c.n_events
        if k <= _LEAF_EVENTS:
            spend(2.0**k)
            return _enumerate(c)
        # a pivot step (two reductions in Python) costs about as much as ~256 numpy assignment
        # evaluations per op: measured on 2 cores, keeps the budget a proxy for wall time
        spend(256.0 * (len(c.ops) + k))
        e = _pivot(c)
        q = float(c.probs[e])
        return q * solve(_condition(c, e, True)) + (1.0 - q) * solve(_condition(c, e, False))

    return min(1.0, max(0.0, solve(circuit)))


def _wilson(successes: int, n: int, confidence: float) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion."""
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p_hat = successes / n
    denom = 1.0 + z * z / n
    centre = (p_hat + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p_hat * (1.0 - p_hat) / n + z * z / (4.0 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _enumerate(circuit: _Circuit) -> float:
    """Exact P(sink) by enumerating the 2^k event assignments in numpy blocks of 2^20.

    The low ``L = min(k, 20)`` events vary inside a block (bit arrays and weights computed once),
    the high ``k - L`` events are scalars per block.
    """
    probs = circuit.probs
    k = probs.size
    n_low = min(k, _BLOCK_BITS)
    idx = np.arange(1 << n_low, dtype=np.int64)
    low_bits = [((idx >> j) & 1).astype(bool) for j in range(n_low)]
    w_low = np.ones(1)
    for j in range(n_low):  # w[i] = prod_j (p_j if bit j of i else 1 - p_j)
        w_low = np.concatenate([w_low * (1.0 - probs[j]), w_low * probs[j]])
    total = 0.0
    n_high = k - n_low
    for block in range(1 << n_high):
        w_high = 1.0
        high_bits = []
        for j in range(n_high):
            bit = bool((block >> j) & 1)
            p = probs[n_low + j]
            w_high *= p if bit else (1.0 - p)
            high_bits.append(np.bool_(bit))
        if w_high == 0.0:
            continue
        sink = circuit.evaluate(low_bits + high_bits)
        if isinstance(sink, np.ndarray):
            total += w_high * float(w_low[sink].sum())
        elif sink:
            total += w_high * float(w_low.sum())
    return min(1.0, max(0.0, total))


def _monte_carlo_common(circuits: Sequence[_Circuit], samples: int, rng: np.random.Generator) -> list[int]:
    """Hit counts of several circuits over the *same* samples of their events (common random
    numbers): events with the same label get the same draw in every circuit. For the three
    architectures of one graph, compiled unreduced so that labels name raw events, this keeps
    PS <= SS <= ML sample by sample (each adds fault paths to the previous one), so the
    estimates respect the ordering of paper Theorem 3 exactly, not only in expectation."""
    universe = sorted({label for c in circuits for label in c.labels})
    index = {label: j for j, label in enumerate(universe)}
    prob_of: dict[str, float] = {}
    for c in circuits:
        for label, q in zip(c.labels, c.probs):
            prob_of[label] = float(q)
    probs = np.asarray([prob_of[label] for label in universe], dtype=float)[:, None]
    k = len(universe)
    picks = [[index[label] for label in c.labels] for c in circuits]
    batch = int(max(1024, min(1 << 18, (1 << 22) // max(k, 1))))
    hits = [0] * len(circuits)
    done = 0
    while done < samples:
        n = min(batch, samples - done)
        draws = rng.random((k, n)) < probs
        for i, c in enumerate(circuits):
            if c.sink_const is not None:
                hits[i] += n if c.sink_const else 0
                continue
            sink = c.evaluate([draws[j] for j in picks[i]])
            hits[i] += int(np.count_nonzero(sink)) if isinstance(sink, np.ndarray) else (n if sink else 0)
        done += n
    return hits


def _monte_carlo(circuit: _Circuit, samples: int, rng: np.random.Generator) -> int:
    """Number of samples (of ``samples``) in which the sink is faulty; batches of ≈ 4 M draws."""
    probs = circuit.probs[:, None]
    k = circuit.probs.size
    batch = int(max(1024, min(1 << 18, (1 << 22) // max(k, 1))))
    hits = 0
    done = 0
    while done < samples:
        n = min(batch, samples - done)
        draws = rng.random((k, n)) < probs
        sink = circuit.evaluate(list(draws))
        hits += int(np.count_nonzero(sink))
        done += n
    return hits
