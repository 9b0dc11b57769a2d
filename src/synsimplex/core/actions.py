"""Value types of the cooperative action selection (paper §Method, "Safety Layer to ML Layer
Communication", Algorithm 1; docs/design.md "Core").

These types are generic over the action type: an action can be anything (an AV ``Control``,
a drone's climb rate, an integer index). Nothing here knows about vehicles or LiDAR.

* :class:`Constraint` — one safety constraint of C_S (a name, a description and any data).
* :class:`Check` — what a verifier may return instead of a plain ``bool``: the verdict plus the
  violated constraints.
* :class:`Verdict` — one recorded call of the verifier ``Ver(x, a)``.
* :class:`Decision` — the outcome of one call of Algorithm 1: the branch taken (``accepted``,
  ``recomputed``, ``fallback``), the action, the guardrails f_S2M(C_S) sent, the verdicts, the
  faults caught and the time spent (s).
* :class:`DecisionLog` — many decisions: counts per branch, latency percentiles, JSON.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from synsimplex.validation import BOOL_TYPES

A = TypeVar("A")

Branch = Literal["accepted", "recomputed", "fallback"]
BRANCHES: tuple[Branch, ...] = ("accepted", "recomputed", "fallback")

Subject = Literal["proposal", "recomputed", "safe_action"]


@dataclass(frozen=True)
class Constraint:
    """One safety constraint of the set C_S (paper §Method, Algorithm 1).

    Attributes:
        name: short identifier, e.g. ``"speed_cap"``.
        description: human-readable statement, e.g. ``"speed <= 12.3 m/s"``.
        data: any payload the guardrail conversion f_S2M needs (a number, a polygon, ...).
    """

    name: str
    description: str = ""
    data: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Constraint.name must be a non-empty string, got {self.name!r}")


@dataclass(frozen=True)
class Check:
    """A verifier's answer with its reasons: ``ok`` is Ver(x, a); ``violated`` lists the
    constraints of C_S that ``a`` breaks (empty when ``ok``)."""

    ok: bool
    violated: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.ok, BOOL_TYPES):
            raise ValueError(f"Check.ok must be a bool, got {self.ok!r}")
        object.__setattr__(self, "ok", bool(self.ok))
        object.__setattr__(self, "violated", tuple(self.violated))

    def __bool__(self) -> bool:
        return self.ok


#: the answer "verified, nothing violated": one shared instance (a Check is frozen), for verifiers
#: that answer it every tick (issue 19, dec10)
CHECK_OK = Check(True)


#: the default of a field with a default factory in the explicit ``__init__`` below
_FACTORY: Any = object()


@dataclass(frozen=True, init=False)
class Verdict:
    """One recorded verifier call Ver(x, a).

    Attributes:
        subject: which action was checked: ``"proposal"`` (a_M), ``"recomputed"`` (â_M) or
            ``"safe_action"`` (a_safe, only when the caller asks to check it).
        ok: the verdict; ``False`` also when the verifier raised or returned a non-bool (fail-safe).
        elapsed_s: wall time of the call, s.
        violated: constraints the verifier reported as violated (from a :class:`Check`).
        error: the exception text when the verifier itself failed, else ``None``.
    """

    subject: Subject
    ok: bool
    elapsed_s: float
    violated: tuple[Constraint, ...] = ()
    error: str | None = None

    # (issue 19, dec10) the dataclass's own __init__, written out: a frozen dataclass's generated one
    # sets each field through object.__setattr__, ~3x the cost, and Algorithm 1 makes one to three
    # Verdicts and Decisions per tick. The same parameters, defaults and values
    # (tests/core/test_arbiter.py checks them against the generated ones); no __post_init__.
    def __init__(self, subject: Subject, ok: bool, elapsed_s: float, violated: tuple[Constraint, ...] = (),
                 error: str | None = None) -> None:
        d = self.__dict__
        d["subject"], d["ok"], d["elapsed_s"], d["violated"], d["error"] = subject, ok, elapsed_s, violated, error


@dataclass(frozen=True, init=False)
class Decision(Generic[A]):
    """Outcome of one call of Algorithm 1 (:func:`synsimplex.core.arbiter.select_action`).

    Attributes:
        branch: ``"accepted"`` (a* = a_M), ``"recomputed"`` (a* = â_M) or ``"fallback"`` (a* = a_safe).
        action: the chosen action a*.
        constraints_sent: the guardrails f_S2M(C_S) handed to ``recompute`` (``None`` when the
            proposal was accepted, or when no guardrails could be built).
        verdicts: the verifier calls, in order.
        elapsed_s: total wall time of the selection, s.
        proposal: a_M as proposed (``None`` if there was none or it raised).
        recomputed: â_M as returned by ``recompute`` (``None`` if not asked, none possible or it raised).
        faults: descriptions of the faults caught (exceptions of the proposal, the guardrail
            conversion, the recomputation or the verifier; a missing proposal).
        timing_s: wall time per step, s: ``propose``, ``verify``, ``guardrails``, ``recompute``.
        reason: one line saying why this branch was taken.
    """

    branch: Branch
    action: A
    constraints_sent: Any
    verdicts: tuple[Verdict, ...]
    elapsed_s: float
    proposal: A | None = None
    recomputed: A | None = None
    faults: tuple[str, ...] = ()
    timing_s: dict[str, float] = field(default_factory=dict)
    reason: str = ""

    # (issue 19, dec10) written out, as Verdict's: ``timing_s`` omitted is a new dict
    def __init__(self, branch: Branch, action: A, constraints_sent: Any, verdicts: tuple[Verdict, ...],
                 elapsed_s: float, proposal: A | None = None, recomputed: A | None = None, faults: tuple[str, ...] = (),
                 timing_s: dict[str, float] = _FACTORY, reason: str = "") -> None:
        d = self.__dict__
        d["branch"], d["action"], d["constraints_sent"], d["verdicts"], d["elapsed_s"] = (
            branch, action, constraints_sent, verdicts, elapsed_s)
        d["proposal"], d["recomputed"], d["faults"], d["reason"] = proposal, recomputed, faults, reason
        d["timing_s"] = {} if timing_s is _FACTORY else timing_s

    def with_action(self, action: Any) -> "Decision[Any]":
        """This decision with ``action`` as its action: ``dataclasses.replace(self, action=action)``
        without its per-field lookups (issue 19, dec10: the safety layer's fallback puts its
        verified a_safe in)."""
        return Decision(self.branch, action, self.constraints_sent, self.verdicts, self.elapsed_s, self.proposal,
                        self.recomputed, self.faults, self.timing_s, self.reason)

    def to_dict(self, encode: Callable[[Any], Any] | None = None) -> dict[str, Any]:
        """JSON-ready view; ``encode`` turns actions and guardrails into JSON values
        (default: :func:`to_jsonable`)."""
        enc = encode or to_jsonable
        return {
            "branch": self.branch,
            "action": enc(self.action),
            "proposal": enc(self.proposal),
            "recomputed": enc(self.recomputed),
            "constraints_sent": enc(self.constraints_sent),
            "verdicts": [
                {
                    "subject": v.subject,
                    "ok": v.ok,
                    "elapsed_s": v.elapsed_s,
                    "violated": [enc(c) for c in v.violated],
                    "error": v.error,
                }
                for v in self.verdicts
            ],
            "faults": list(self.faults),
            "elapsed_s": self.elapsed_s,
            "timing_s": dict(self.timing_s),
            "reason": self.reason,
        }


def to_jsonable(value: Any) -> Any:
    """Best-effort conversion of an action / guardrail / constraint to JSON values.

    Dataclasses become dicts, tuples and sets lists, numpy scalars and arrays Python numbers and
    lists, non-finite floats the strings ``"inf"``, ``"-inf"``, ``"nan"`` (JSON has no such
    numbers); anything else unknown becomes its ``repr``.
    """
    if value is None or isinstance(value, (bool, str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else ("nan" if math.isnan(value) else ("inf" if value > 0 else "-inf"))
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, np.ndarray):
        return [to_jsonable(v) for v in value.tolist()]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [to_jsonable(v) for v in value]
    return repr(value)


class DecisionLog(Generic[A]):
    """An append-only record of many :class:`Decision` s.

    ``counts()`` gives the number of decisions per branch, ``latency_percentiles()`` the
    selection latency (s) percentiles, ``to_json()`` / ``save()`` serialize everything.
    """

    def __init__(self, decisions: Iterable[Decision[A]] = ()) -> None:
        self._decisions: list[Decision[A]] = []
        self.extend(decisions)

    def append(self, decision: Decision[A]) -> Decision[A]:
        """Add one decision; returns it (so ``log.append(select_action(...))`` reads well)."""
        if not isinstance(decision, Decision):
            raise TypeError(f"DecisionLog.append expects a Decision, got {type(decision).__name__}")
        self._decisions.append(decision)
        return decision

    def extend(self, decisions: Iterable[Decision[A]]) -> None:
        for d in decisions:
            self.append(d)

    def __len__(self) -> int:
        return len(self._decisions)

    def __iter__(self) -> Iterator[Decision[A]]:
        return iter(self._decisions)

    def __getitem__(self, index: int) -> Decision[A]:
        return self._decisions[index]

    @property
    def decisions(self) -> tuple[Decision[A], ...]:
        return tuple(self._decisions)

    def counts(self) -> dict[str, int]:
        """Number of decisions per branch (every branch present, possibly 0)."""
        out = {b: 0 for b in BRANCHES}
        for d in self._decisions:
            out[d.branch] += 1
        return out

    def fractions(self) -> dict[str, float]:
        """Share of decisions per branch (0 for all when the log is empty)."""
        n = len(self._decisions)
        return {b: (c / n if n else 0.0) for b, c in self.counts().items()}

    def n_faults(self) -> int:
        """Number of decisions during which at least one fault was caught."""
        return sum(1 for d in self._decisions if d.faults)

    def latency_percentiles(self, percentiles: Sequence[float] = (50.0, 90.0, 99.0)) -> dict[str, float]:
        """Selection latency statistics, s: ``p50``, ``p90``, ``p99`` (or the ones asked),
        ``mean`` and ``max``. All NaN when the log is empty."""
        for q in percentiles:
            if not (isinstance(q, (int, float)) and 0.0 <= q <= 100.0):
                raise ValueError(f"percentile must be a number in [0, 100], got {q!r}")
        keys = [f"p{q:g}" for q in percentiles]
        if not self._decisions:
            return {**{k: math.nan for k in keys}, "mean": math.nan, "max": math.nan}
        t = np.array([d.elapsed_s for d in self._decisions], dtype=float)
        vals = np.percentile(t, list(percentiles))
        return {**{k: float(v) for k, v in zip(keys, vals)}, "mean": float(t.mean()), "max": float(t.max())}

    def summary(self) -> dict[str, Any]:
        """Counts, fractions, faults and latency percentiles, JSON-ready."""
        return {
            "n": len(self._decisions),
            "counts": self.counts(),
            "fractions": self.fractions(),
            "n_with_faults": self.n_faults(),
            "latency_s": {k: to_jsonable(v) for k, v in self.latency_percentiles().items()},
        }

    def to_dict(self, encode: Callable[[Any], Any] | None = None, include_decisions: bool = True) -> dict[str, Any]:
        out = self.summary()
        if include_decisions:
            out["decisions"] = [d.to_dict(encode) for d in self._decisions]
        return out

    def to_json(self, encode: Callable[[Any], Any] | None = None, include_decisions: bool = True, indent: int | None = 1) -> str:
        """The log as a JSON string (strict JSON: no NaN / Infinity literals)."""
        return json.dumps(self.to_dict(encode, include_decisions), indent=indent, allow_nan=False)

    def save(self, path: str | os.PathLike[str], encode: Callable[[Any], Any] | None = None, include_decisions: bool = True) -> Path:
        """Write the JSON atomically (temporary file + rename, docs/design.md "Errors")."""
        target = Path(path)
        text = self.to_json(encode, include_decisions)
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(tmp, target)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return target
