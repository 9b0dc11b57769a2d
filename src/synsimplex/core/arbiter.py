"""Algorithm 1 — Safety-to-ML cooperative action selection (paper §Method, "Safety Layer to ML
Layer Communication"; docs/design.md "Core").

::

    if Ver(x, a_M):                       a* = a_M          branch "accepted"
    else:
        send f_S2M(C_S), ask â_M = recompute(x, f_S2M(C_S))
        if â_M exists and Ver(x, â_M):    a* = â_M          branch "recomputed"
        else:                             a* = a_safe       branch "fallback"

Theorem 1 (Safety of S2M): if ``verify`` is sound (Ver(x, a) ⇒ a ∈ S(x), Assumption 1) and
``safe_action`` ∈ S(x) (Assumption 2), the returned action is in S(x) — whatever the ML layer
does. This module keeps that true in the presence of faults: an exception raised while producing
the proposal, building the guardrails or recomputing is recorded and ends in the fallback; a
verifier that raises or returns something other than a bool counts as "not verified". The only
actions ever returned are a verified a_M, a verified â_M, or a_safe.

Perception Simplex (PS) is the special case without recomputation: pass ``recompute=None`` (or,
literally as in the paper, :func:`perception_simplex_recompute`, whose recomputation is a_safe).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from synsimplex.core.actions import Check, Constraint, Decision, DecisionLog, Subject, Verdict
from synsimplex.validation import BOOL_TYPES

A = TypeVar("A")
S = TypeVar("S")

Verifier = Callable[[Any, Any], "bool | Check"]
Recompute = Callable[[Any, Any], Any]
ToGuardrails = Callable[[Any, Any], Any]


@dataclass(frozen=True)
class Deferred(Generic[A]):
    """A proposal that is computed inside :func:`select_action`, so that an exception raised by
    the ML layer while proposing is caught, timed and recorded as a fault (→ fallback).

    Build it with :func:`defer`: ``select_action(x, defer(ml.step, obs), ...)``.
    """

    fn: Callable[..., A]
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)

    def __call__(self) -> A:
        return self.fn(*self.args, **self.kwargs)


def defer(fn: Callable[..., A], *args: Any, **kwargs: Any) -> Deferred[A]:
    """Wrap ``fn(*args, **kwargs)`` as a proposal evaluated inside :func:`select_action`."""
    if not callable(fn):
        raise TypeError(f"defer: fn must be callable, got {fn!r}")
    return Deferred(fn, tuple(args), dict(kwargs))


def perception_simplex_recompute(safe_action: A) -> Callable[[Any, Any], A]:
    """The recomputation of Perception Simplex: always a_safe (paper §Method: "PS can be viewed as
    a special case of this algorithm in which the recomputed action is fixed to a_safe")."""

    def recompute(_state: Any, _guardrails: Any) -> A:
        return safe_action

    return recompute


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _run_verify(
    verify: Verifier, state: Any, action: Any, subject: Subject, faults: list[str], timing: dict[str, float]
) -> Verdict:
    """One call of Ver(x, a); a raising or non-bool verifier yields ok=False (fail-safe)."""
    t0 = time.perf_counter()
    violated: tuple[Constraint, ...] = ()
    error: str | None = None
    try:
        result = verify(state, action)
    except Exception as exc:  # the verifier is part of the safety layer: fail safe, keep the record
        ok, error = False, _describe(exc)
        faults.append(f"verifier raised on the {subject}: {error}")
    else:
        if isinstance(result, Check):
            ok, violated = result.ok, result.violated
        elif isinstance(result, BOOL_TYPES):
            ok = bool(result)
        else:
            ok = False
            error = f"verifier returned {type(result).__name__} {result!r}, expected bool or Check"
            faults.append(f"{error} (for the {subject}); treated as not verified")
    dt = time.perf_counter() - t0
    timing["verify"] = timing.get("verify", 0.0) + dt
    # (positional: a frozen dataclass's keyword call costs more; the fields' order of Verdict)
    return Verdict(subject, ok, dt, violated, error)


def select_action(
    state: S,
    proposal: A | Deferred[A] | None,
    verify: Verifier,
    recompute: Recompute | None,
    safe_action: A,
    to_guardrails: ToGuardrails | None = None,
    *,
    check_safe_action: bool = False,
) -> Decision[A]:
    """Algorithm 1 of the paper: choose a* ∈ {a_M, â_M, a_safe} (paper §Method, Theorem 1).

    Args:
        state: the current state x (any type; passed through to the callables).
        proposal: a_M, the ML layer's action; a :class:`Deferred` (see :func:`defer`) to compute
            it here so that its exceptions are caught; ``None`` = the ML layer produced nothing
            this step (a fault).
        verify: Ver(x, a) → ``bool`` or :class:`~synsimplex.core.actions.Check`. Must be sound
            (Assumption 1) for Theorem 1 to hold. Raising or returning anything else counts as
            "not verified".
        recompute: ``recompute(x, guardrails)`` → â_M, or ``None`` when no recomputation is
            possible. ``recompute=None`` means Perception Simplex (no recomputation: a_M
            rejected → a_safe).
        safe_action: a_safe, which must be in S(x) (Assumption 2). Returned as is on fallback.
        to_guardrails: ``to_guardrails(x, a_M)`` → f_S2M(C_S), the guardrails handed to
            ``recompute``; without it ``recompute`` receives ``None``. ``a_M`` is ``None`` when
            the proposal was missing or raised.
        check_safe_action: also run Ver(x, a_safe) on fallback and record it (diagnostics of
            Assumption 2; a failing check is reported as a fault, the action stays a_safe).

    Returns:
        a :class:`~synsimplex.core.actions.Decision` with the branch, the action, the guardrails
        sent, the verdicts, the faults caught and the time spent (s).
    """
    _check_callables(verify, recompute, to_guardrails)
    run = _Selection(state, verify, safe_action, check_safe_action)

    # 1. a_M
    run.propose(proposal)
    a_m = run.a_m

    # 2. Ver(x, a_M)
    if a_m is not None:
        v = run.verify(a_m, "proposal")
        if v.ok:
            return run.finish("accepted", a_m, "proposal verified")
        why = "proposal failed Ver(x, a_M)"
    else:
        why = "no valid proposal"

    # 3. Perception Simplex: no recomputation
    if recompute is None:
        return run.finish("fallback", safe_action, f"{why}; no recomputation (Perception Simplex)")

    return _recompute_and_verify(run, recompute, to_guardrails, why)


def _recompute_and_verify(
    run: _Selection, recompute: Recompute, to_guardrails: ToGuardrails | None, why: str
) -> Decision[A]:
    """Steps 4–6 of Algorithm 1 (paper §Method) after a_M was rejected or missing: the guardrails
    f_S2M(C_S), â_M = recompute(x, f_S2M(C_S)) and Ver(x, â_M); a_safe on any failure."""
    state, safe_action, a_m = run.state, run.safe_action, run.a_m
    # 4. f_S2M(C_S)
    guardrails: Any = None
    if to_guardrails is not None:
        ok, guardrails = run.timed("guardrails", "to_guardrails", to_guardrails, state, a_m)
        if not ok:  # cannot tell the ML layer what to respect: fail safe
            return run.finish("fallback", safe_action, f"{why}; guardrail conversion failed")

    # 5. â_M = recompute(x, f_S2M(C_S))
    ok, a_hat = run.timed("recompute", "recompute", recompute, state, guardrails)
    if not ok:  # an ML-layer fault during recomputation
        return run.finish("fallback", safe_action, f"{why}; recomputation raised", guardrails)
    if a_hat is None:
        return run.finish("fallback", safe_action, f"{why}; no recomputation possible", guardrails)

    # 6. Ver(x, â_M)
    if run.verify(a_hat, "recomputed").ok:
        return run.finish("recomputed", a_hat, f"{why}; recomputed action verified", guardrails, a_hat)
    return run.finish("fallback", safe_action, f"{why}; recomputed action failed Ver(x, â_M)", guardrails, a_hat)


def _check_callables(verify: Any, recompute: Any, to_guardrails: Any) -> None:
    if not callable(verify):
        raise TypeError(f"select_action: verify must be callable, got {verify!r}")
    if recompute is not None and not callable(recompute):
        raise TypeError(f"select_action: recompute must be callable or None, got {recompute!r}")
    if to_guardrails is not None and not callable(to_guardrails):
        raise TypeError(f"select_action: to_guardrails must be callable or None, got {to_guardrails!r}")


class _Selection:
    """The record of one :func:`select_action` call as it runs: faults, verdicts, timing (s)."""

    def __init__(self, state: Any, verifier: Verifier, safe_action: Any, check_safe_action: bool) -> None:
        self.state = state
        self.verifier = verifier
        self.safe_action = safe_action
        self.check_safe_action = check_safe_action
        self.t_start = time.perf_counter()
        self.faults: list[str] = []
        self.verdicts: list[Verdict] = []
        self.timing: dict[str, float] = {}
        self.a_m: Any = None

    def propose(self, proposal: Any) -> None:
        """a_M: a value, ``None`` (no proposal: a fault) or a :class:`Deferred` run here."""
        if isinstance(proposal, Deferred):
            t0 = time.perf_counter()
            try:
                self.a_m = proposal()
            except Exception as exc:  # an ML-layer fault: record it, continue towards recompute/fallback
                self.faults.append(f"proposal raised {_describe(exc)}")
                self.a_m = None
            self.timing["propose"] = time.perf_counter() - t0
            if self.a_m is None and not self.faults:
                self.faults.append("proposal returned None (no action)")
        elif proposal is None:
            self.faults.append("no proposal (None)")
        else:
            self.a_m = proposal

    def verify(self, action: Any, subject: Subject) -> Verdict:
        v = _run_verify(self.verifier, self.state, action, subject, self.faults, self.timing)
        self.verdicts.append(v)
        return v

    def timed(self, key: str, name: str, fn: Callable[..., Any], *args: Any) -> tuple[bool, Any]:
        """``(True, fn(*args))``, or ``(False, None)`` with the fault recorded when it raises."""
        t0 = time.perf_counter()
        try:
            out = fn(*args)
        except Exception as exc:  # an ML-layer (or conversion) fault: fail safe, keep the record
            self.faults.append(f"{name} raised {_describe(exc)}")
            return False, None
        finally:
            self.timing[key] = time.perf_counter() - t0
        return True, out

    def finish(self, branch: str, action: Any, reason: str, guardrails: Any = None, recomputed: Any = None) -> Decision[Any]:
        if branch == "fallback" and self.check_safe_action:
            if not self.verify(action, "safe_action").ok:
                self.faults.append("a_safe failed Ver(x, a_safe): Assumption 2 (a_safe in S(x)) may not hold")
        # (positional, in the fields' order of Decision: branch, action, constraints_sent, verdicts,
        # elapsed_s, proposal, recomputed, faults, timing_s, reason; a keyword call costs more)
        return Decision(
            branch,  # type: ignore[arg-type]
            action, guardrails, tuple(self.verdicts), time.perf_counter() - self.t_start, self.a_m, recomputed,
            tuple(self.faults), self.timing, reason,
        )


class Arbiter(Generic[A]):
    """Algorithm 1 with fixed callables and a :class:`DecisionLog` of every selection.

    ``Arbiter(verify, recompute, safe_action, to_guardrails).select(x, a_M)`` is
    ``select_action(x, a_M, verify, recompute, safe_action, to_guardrails)`` appended to ``log``.
    ``safe_action`` may be a value or a function of the state (``safe_action_of(x)``).
    """

    def __init__(
        self,
        verify: Verifier,
        recompute: Recompute | None,
        safe_action: A | None = None,
        to_guardrails: ToGuardrails | None = None,
        *,
        safe_action_of: Callable[[Any], A] | None = None,
        check_safe_action: bool = False,
        log: DecisionLog[A] | None = None,
    ) -> None:
        if (safe_action is None) == (safe_action_of is None):
            raise ValueError("Arbiter needs exactly one of safe_action (a value) or safe_action_of (a function of the state)")
        self.verify = verify
        self.recompute = recompute
        self.safe_action = safe_action
        self.safe_action_of = safe_action_of
        self.to_guardrails = to_guardrails
        self.check_safe_action = check_safe_action
        self.log: DecisionLog[A] = log if log is not None else DecisionLog()

    def select(self, state: Any, proposal: A | Deferred[A] | None) -> Decision[A]:
        """Run Algorithm 1 for one step and log the decision."""
        a_safe = self.safe_action if self.safe_action_of is None else self.safe_action_of(state)
        return self.log.append(
            select_action(
                state,
                proposal,
                self.verify,
                self.recompute,
                a_safe,  # type: ignore[arg-type]
                self.to_guardrails,
                check_safe_action=self.check_safe_action,
            )
        )
