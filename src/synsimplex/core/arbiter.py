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
    return Verdict(subject=subject, ok=ok, elapsed_s=dt, violated=violated, error=error)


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
    if not callable(verify):
        raise TypeError(f"select_action: verify must be callable, got {verify!r}")
    if recompute is not None and not callable(recompute):
        raise TypeError(f"select_action: recompute must be callable or None, got {recompute!r}")
    if to_guardrails is not None and not callable(to_guardrails):
        raise TypeError(f"select_action: to_guardrails must be callable or None, got {to_guardrails!r}")

    t_start = time.perf_counter()
    faults: list[str] = []
    verdicts: list[Verdict] = []
    timing: dict[str, float] = {}

    def finish(branch: str, action: Any, reason: str, guardrails: Any = None, recomputed: Any = None) -> Decision[A]:
        if branch == "fallback" and check_safe_action:
            v = _run_verify(verify, state, action, "safe_action", faults, timing)
            verdicts.append(v)
            if not v.ok:
                faults.append("a_safe failed Ver(x, a_safe): Assumption 2 (a_safe in S(x)) may not hold")
        return Decision(
            branch=branch,  # type: ignore[arg-type]
            action=action,
            constraints_sent=guardrails,
            verdicts=tuple(verdicts),
            elapsed_s=time.perf_counter() - t_start,
            proposal=a_m,
            recomputed=recomputed,
            faults=tuple(faults),
            timing_s=timing,
            reason=reason,
        )

    # 1. a_M
    a_m: Any = None
    if isinstance(proposal, Deferred):
        t0 = time.perf_counter()
        try:
            a_m = proposal()
        except Exception as exc:  # an ML-layer fault: record it, continue towards recompute/fallback
            faults.append(f"proposal raised {_describe(exc)}")
            a_m = None
        timing["propose"] = time.perf_counter() - t0
        if a_m is None and not faults:
            faults.append("proposal returned None (no action)")
    elif proposal is None:
        faults.append("no proposal (None)")
    else:
        a_m = proposal

    # 2. Ver(x, a_M)
    if a_m is not None:
        v = _run_verify(verify, state, a_m, "proposal", faults, timing)
        verdicts.append(v)
        if v.ok:
            return finish("accepted", a_m, "proposal verified")
        why = "proposal failed Ver(x, a_M)"
    else:
        why = "no valid proposal"

    # 3. Perception Simplex: no recomputation
    if recompute is None:
        return finish("fallback", safe_action, f"{why}; no recomputation (Perception Simplex)")

    # 4. f_S2M(C_S)
    guardrails: Any = None
    if to_guardrails is not None:
        t0 = time.perf_counter()
        try:
            guardrails = to_guardrails(state, a_m)
        except Exception as exc:  # cannot tell the ML layer what to respect: fail safe
            faults.append(f"to_guardrails raised {_describe(exc)}")
            timing["guardrails"] = time.perf_counter() - t0
            return finish("fallback", safe_action, f"{why}; guardrail conversion failed")
        timing["guardrails"] = time.perf_counter() - t0

    # 5. â_M = recompute(x, f_S2M(C_S))
    t0 = time.perf_counter()
    try:
        a_hat = recompute(state, guardrails)
    except Exception as exc:  # an ML-layer fault during recomputation
        timing["recompute"] = time.perf_counter() - t0
        faults.append(f"recompute raised {_describe(exc)}")
        return finish("fallback", safe_action, f"{why}; recomputation raised", guardrails)
    timing["recompute"] = time.perf_counter() - t0
    if a_hat is None:
        return finish("fallback", safe_action, f"{why}; no recomputation possible", guardrails)

    # 6. Ver(x, â_M)
    v = _run_verify(verify, state, a_hat, "recomputed", faults, timing)
    verdicts.append(v)
    if v.ok:
        return finish("recomputed", a_hat, f"{why}; recomputed action verified", guardrails, a_hat)
    return finish("fallback", safe_action, f"{why}; recomputed action failed Ver(x, â_M)", guardrails, a_hat)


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
