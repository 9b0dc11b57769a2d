"""Algorithm 1 (paper §Method, S2M): branches, fault handling, records, and Theorem 1 as a
property test (plus the counter-example with an unsound verifier)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, find, given, settings

from synsimplex.core import arbiter
from synsimplex.core import (
    Arbiter,
    Check,
    Constraint,
    Decision,
    DecisionLog,
    defer,
    perception_simplex_recompute,
    select_action,
)

# A generic, non-AV example: a drone's vertical speed command (m/s) under an altitude ceiling.
CEILING_M = 120.0
DT_S = 1.0


@dataclass(frozen=True)
class Drone:
    altitude_m: float


def altitude_ok(x: Drone, climb_mps: float) -> bool:
    """Ver(x, a): the altitude after one step stays at or below the ceiling."""
    return x.altitude_m + climb_mps * DT_S <= CEILING_M


def guardrails(x: Drone, _a: float | None) -> dict[str, float]:
    return {"max_climb_mps": (CEILING_M - x.altitude_m) / DT_S}


HOVER = 0.0


def test_accepted_branch_returns_the_proposal_and_sends_nothing():
    d = select_action(Drone(100.0), 5.0, altitude_ok, lambda x, g: 0.0, HOVER, guardrails)
    assert d.branch == "accepted" and d.action == 5.0
    assert d.constraints_sent is None
    assert [(v.subject, v.ok) for v in d.verdicts] == [("proposal", True)]
    assert d.faults == () and d.elapsed_s >= 0.0 and d.proposal == 5.0


def test_recomputed_branch_gets_the_guardrails():
    seen = {}

    def recompute(x, g):
        seen["g"] = g
        return min(30.0, g["max_climb_mps"])

    d = select_action(Drone(110.0), 30.0, altitude_ok, recompute, HOVER, guardrails)
    assert d.branch == "recomputed" and d.action == pytest.approx(10.0)
    assert seen["g"] == {"max_climb_mps": pytest.approx(10.0)}
    assert d.constraints_sent == seen["g"]
    assert [(v.subject, v.ok) for v in d.verdicts] == [("proposal", False), ("recomputed", True)]
    assert d.recomputed == pytest.approx(10.0)
    assert set(d.timing_s) >= {"verify", "guardrails", "recompute"}


def test_fallback_when_the_recomputation_also_fails():
    d = select_action(Drone(110.0), 30.0, altitude_ok, lambda x, g: 20.0, HOVER, guardrails)
    assert d.branch == "fallback" and d.action == HOVER
    assert [(v.subject, v.ok) for v in d.verdicts] == [("proposal", False), ("recomputed", False)]
    assert d.recomputed == 20.0 and "failed" in d.reason


def test_fallback_when_no_recomputation_is_possible():
    d = select_action(Drone(110.0), 30.0, altitude_ok, lambda x, g: None, HOVER, guardrails)
    assert d.branch == "fallback" and d.action == HOVER and "no recomputation possible" in d.reason
    assert d.constraints_sent == {"max_climb_mps": pytest.approx(10.0)}


def _boom(*_args):
    raise RuntimeError("planner crashed")


@pytest.mark.parametrize(
    "kwargs, fault",
    [
        ({"proposal": defer(_boom)}, "proposal raised RuntimeError: planner crashed"),
        ({"proposal": None}, "no proposal"),
        ({"proposal": defer(lambda: None)}, "proposal returned None"),
        ({"recompute": _boom}, "recompute raised RuntimeError"),
        ({"to_guardrails": _boom}, "to_guardrails raised RuntimeError"),
        ({"verify": _boom}, "verifier raised"),
        ({"verify": lambda x, a: "yes"}, "expected bool or Check"),
        ({"verify": lambda x, a: 1}, "expected bool or Check"),
    ],
)
def test_faults_end_in_the_fallback_and_are_recorded(kwargs, fault):
    call = {
        "state": Drone(110.0),
        "proposal": 30.0,
        "verify": altitude_ok,
        "recompute": lambda x, g: 30.0,  # unsafe: a fault elsewhere must not let it through either
        "safe_action": HOVER,
        "to_guardrails": guardrails,
    }
    call.update(kwargs)
    d = select_action(**call)
    assert d.branch == "fallback" and d.action == HOVER
    assert any(fault in f for f in d.faults), d.faults


def test_deferred_proposal_is_evaluated_inside_and_timed():
    d = select_action(Drone(0.0), defer(lambda v: v * 2, 3.0), altitude_ok, None, HOVER)
    assert d.branch == "accepted" and d.action == 6.0 and "propose" in d.timing_s


def test_proposal_missing_but_recomputation_verified_is_used():
    d = select_action(Drone(0.0), None, altitude_ok, lambda x, g: 1.0, HOVER, guardrails)
    assert d.branch == "recomputed" and d.action == 1.0 and d.faults == ("no proposal (None)",)


def test_check_results_record_the_violated_constraints():
    cap = Constraint("ceiling", "altitude <= 120 m", CEILING_M)

    def verify(x, a):
        return Check(True) if altitude_ok(x, a) else Check(False, (cap,))

    d = select_action(Drone(119.0), 5.0, verify, None, HOVER)
    assert d.branch == "fallback" and d.verdicts[0].violated == (cap,)
    with pytest.raises(ValueError, match="Check.ok"):
        Check("true")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Constraint.name"):
        Constraint("")


def test_perception_simplex_is_the_special_case_recompute_equals_safe_action():
    for altitude in (0.0, 100.0, 119.0, 125.0):
        for climb in (-5.0, 0.0, 1.0, 50.0):
            x = Drone(altitude)
            none = select_action(x, climb, altitude_ok, None, HOVER)
            literal = select_action(x, climb, altitude_ok, perception_simplex_recompute(HOVER), HOVER)
            assert none.action == literal.action
            assert (none.branch == "accepted") == (literal.branch == "accepted")


def test_check_safe_action_reports_a_broken_assumption_2():
    # above the ceiling even hovering fails Ver: the tool says so but still returns a_safe
    d = select_action(Drone(130.0), 1.0, altitude_ok, None, HOVER, check_safe_action=True)
    assert d.branch == "fallback" and d.action == HOVER
    assert d.verdicts[-1].subject == "safe_action" and not d.verdicts[-1].ok
    assert any("Assumption 2" in f for f in d.faults)


def test_bad_callables_are_rejected_up_front():
    with pytest.raises(TypeError, match="verify"):
        select_action(Drone(0.0), 1.0, None, None, HOVER)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="recompute"):
        select_action(Drone(0.0), 1.0, altitude_ok, 3, HOVER)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="defer"):
        defer(3)  # type: ignore[arg-type]


def test_decision_log_counts_percentiles_and_json(tmp_path):
    arb = Arbiter(altitude_ok, lambda x, g: min(5.0, g["max_climb_mps"]), HOVER, guardrails)
    for alt in range(0, 125, 5):
        arb.select(Drone(float(alt)), 8.0)
    arb.select(Drone(10.0), defer(_boom))
    log = arb.log
    counts = log.counts()
    assert sum(counts.values()) == len(log) == 26
    # 8 m/s fits below 113 m (23 states 0..110), then 5 m/s recomputations fit at 115; 120 -> hover
    # is verified as a recomputation (0 m/s); the raising proposal is recomputed too
    assert counts["accepted"] == sum(1 for alt in range(0, 125, 5) if alt + 8 <= 120)
    assert counts["recomputed"] + counts["fallback"] == len(log) - counts["accepted"]
    assert log.n_faults() == 1
    lat = log.latency_percentiles()
    assert set(lat) == {"p50", "p90", "p99", "mean", "max"}
    assert 0.0 <= lat["p50"] <= lat["p90"] <= lat["p99"] <= lat["max"]
    data = json.loads(log.to_json())
    assert data["n"] == 26 and data["counts"] == counts
    assert data["decisions"][0]["branch"] == "accepted"
    path = log.save(tmp_path / "sub" / "log.json")
    assert json.loads(path.read_text())["counts"] == counts
    assert not list((tmp_path / "sub").glob("*.tmp"))
    with pytest.raises(ValueError, match="percentile"):
        log.latency_percentiles((150.0,))
    with pytest.raises(TypeError, match="Decision"):
        log.append("accepted")  # type: ignore[arg-type]


def test_empty_log_and_non_finite_values_serialize_as_strict_json():
    log: DecisionLog[float] = DecisionLog()
    assert all(math.isnan(v) for v in log.latency_percentiles().values())
    json.loads(log.to_json())
    d = select_action(Drone(0.0), 500.0, altitude_ok, lambda x, g: None, HOVER, lambda x, a: {"cap": math.inf})
    log.append(d)
    text = log.to_json()
    assert '"inf"' in text and json.loads(text)["decisions"][0]["constraints_sent"] == {"cap": "inf"}


def test_arbiter_needs_exactly_one_safe_action_source():
    with pytest.raises(ValueError, match="exactly one"):
        Arbiter(altitude_ok, None)
    arb = Arbiter(altitude_ok, None, safe_action_of=lambda x: -1.0 if x.altitude_m > CEILING_M else 0.0)
    assert arb.select(Drone(121.0), 3.0).action == -1.0


# ---------------------------------------------------------------------------------------------
# Theorem 1 as a property test
# ---------------------------------------------------------------------------------------------

N_ACTIONS = 12


@st.composite
def selection_cases(draw, sound: bool = True):
    """A random finite state/action problem: S(x) per state, a_safe in S(x), a verifier
    (sound: accepts a subset of S(x); else it may accept anything), random ML behaviour."""
    n_states = draw(st.integers(1, 4))
    safe_sets = [
        frozenset(draw(st.sets(st.integers(0, N_ACTIONS - 1), min_size=1, max_size=N_ACTIONS))) for _ in range(n_states)
    ]
    if sound:
        accepted = [frozenset(draw(st.sets(st.sampled_from(sorted(s))))) for s in safe_sets]
    else:
        accepted = [frozenset(draw(st.sets(st.integers(0, N_ACTIONS - 1)))) for _ in safe_sets]
    x = draw(st.integers(0, n_states - 1))
    a_safe = draw(st.sampled_from(sorted(safe_sets[x])))
    proposal_kind = draw(st.sampled_from(["value", "none", "raises", "deferred"]))
    a_m = draw(st.integers(0, N_ACTIONS - 1))
    recompute_kind = draw(st.sampled_from(["value", "none", "raises", "absent"]))
    a_hat = draw(st.integers(0, N_ACTIONS - 1))
    guard_kind = draw(st.sampled_from(["ok", "raises", "absent"]))
    verify_raises_on = draw(st.sets(st.integers(0, N_ACTIONS - 1), max_size=3))
    return safe_sets, accepted, x, a_safe, proposal_kind, a_m, recompute_kind, a_hat, guard_kind, verify_raises_on


def _run_case(case):
    safe_sets, accepted, x, a_safe, proposal_kind, a_m, recompute_kind, a_hat, guard_kind, raises_on = case

    def verify(state, a):
        if a in raises_on:
            raise ArithmeticError("verifier failure")
        return a in accepted[state]

    def raise_(*_a):
        raise RuntimeError("ML fault")

    proposal = {
        "value": a_m,
        "none": None,
        "raises": defer(raise_),
        "deferred": defer(lambda: a_m),
    }[proposal_kind]
    recompute = {
        "value": lambda s, g: a_hat,
        "none": lambda s, g: None,
        "raises": raise_,
        "absent": None,
    }[recompute_kind]
    to_guardrails = {"ok": lambda s, a: ("keep-out", s), "raises": raise_, "absent": None}[guard_kind]
    return select_action(x, proposal, verify, recompute, a_safe, to_guardrails), safe_sets[x]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(selection_cases(sound=True))
def test_theorem1_sound_verifier_always_yields_a_safe_action(case):
    decision, safe_set = _run_case(case)
    assert isinstance(decision, Decision)
    assert decision.action in safe_set
    # the branch names the action that was returned
    if decision.branch == "accepted":
        assert decision.action == decision.proposal and decision.verdicts[0].ok
    elif decision.branch == "recomputed":
        assert decision.action == decision.recomputed and decision.verdicts[-1].ok
    else:
        assert decision.action == case[3]


def test_theorem1_needs_soundness_counter_example():
    # Theorem 1 rests on Assumption 1: with an unsound verifier hypothesis finds a violating case
    case = find(
        selection_cases(sound=False),
        lambda c: _run_case(c)[0].action not in _run_case(c)[1],
        settings=settings(max_examples=2000, database=None, deadline=None),
    )
    decision, safe_set = _run_case(case)
    assert decision.action not in safe_set and decision.branch in ("accepted", "recomputed")


def _verify_mutant(kind: str):
    """``_run_verify`` with one safeguard of Algorithm 1 removed (the code under test, not its
    assumptions): the proposal or the recomputation taken as verified, or a raising verifier
    read as "verified" (fail-open)."""
    real = arbiter._run_verify

    def mutant(verify, state, action, subject, faults, timing):
        verdict = real(verify, state, action, subject, faults, timing)
        if (kind == "proposal unverified" and subject == "proposal") or (
            kind == "recomputation unverified" and subject == "recomputed"
        ) or (kind == "fail-open verifier" and verdict.error is not None):
            return dataclasses.replace(verdict, ok=True)
        return verdict

    return mutant


def test_theorem1_at_the_edge_and_the_mutant_it_catches(monkeypatch):
    # a sound verifier that accepts exactly S(x) = {1, 2}; the ML proposes 7, just outside
    sound = lambda x, a: a in {1, 2}  # noqa: E731
    d = select_action(0, 7, sound, None, 1)
    assert d.branch == "fallback" and d.action == 1
    assert [(v.subject, v.ok) for v in d.verdicts] == [("proposal", False)]
    d = select_action(0, 2, sound, None, 1)  # the largest safe proposal passes unchanged
    assert d.branch == "accepted" and d.action == 2
    monkeypatch.setattr(arbiter, "_run_verify", _verify_mutant("proposal unverified"))
    assert select_action(0, 7, sound, None, 1).action == 7  # the unsafe action comes out


@pytest.mark.parametrize("kind", ["proposal unverified", "recomputation unverified", "fail-open verifier"])
def test_theorem1_property_finds_each_mutant(monkeypatch, kind):
    # the property of test_theorem1_sound_verifier_always_yields_a_safe_action, over sound
    # verifiers only, fails once a safeguard of select_action is removed
    monkeypatch.setattr(arbiter, "_run_verify", _verify_mutant(kind))
    case = find(
        selection_cases(sound=True),
        lambda c: _run_case(c)[0].action not in _run_case(c)[1],
        settings=settings(max_examples=3000, database=None),
    )
    decision, safe_set = _run_case(case)
    assert decision.action not in safe_set


def test_decision_with_action_is_dataclasses_replace():
    """Issue 19, dec10: ``Decision.with_action`` (the safety layer's fallback) is
    ``dataclasses.replace(d, action=...)`` field for field. Mutant tried: a field left at its
    default (timing_s): this test fails."""
    import dataclasses

    from synsimplex.core.actions import Constraint, Decision, Verdict

    d = Decision(branch="fallback", action="a", constraints_sent=("g",),
                 verdicts=(Verdict("proposal", False, 0.1, (Constraint("c"),), None),), elapsed_s=0.25,
                 proposal="p", recomputed="r", faults=("f",), timing_s={"verify": 0.1}, reason="why")
    got, want = d.with_action("b"), dataclasses.replace(d, action="b")
    assert got == want and type(got) is Decision
    assert [getattr(got, f.name) for f in dataclasses.fields(Decision)] == [
        getattr(want, f.name) for f in dataclasses.fields(Decision)]


def test_verdict_and_decision_construct_as_their_generated_dataclasses():
    """Issue 19, dec10: Verdict's and Decision's explicit ``__init__`` (faster than a frozen
    dataclass's) takes the parameters, defaults and values of the ``__init__`` dataclasses would
    generate from their fields (a reference class made from the same fields), a fresh dict for an
    omitted ``timing_s``, and there is no ``__post_init__`` it would skip. Mutants tried: two fields'
    values swapped in Decision's, Verdict's ``violated`` default (None): this test fails."""
    import dataclasses
    import inspect

    from synsimplex.core.actions import Decision, Verdict

    for cls, args in ((Verdict, ("proposal", True, 0.5, ("c",), "e")),
                      (Decision, ("accepted", "a", "g", ("v",), 0.25, "p", "r", ("f",), {"t": 1.0}, "why"))):
        fields = [(f.name, f.type, f) for f in dataclasses.fields(cls)]
        ref = dataclasses.make_dataclass("Ref" + cls.__name__, fields, frozen=True)
        mine, theirs = inspect.signature(cls.__init__), inspect.signature(ref.__init__)
        assert list(mine.parameters) == list(theirs.parameters)
        for name, p in theirs.parameters.items():
            q = mine.parameters[name]
            assert q.kind == p.kind
            if p.default is not inspect.Parameter.empty and p.default is not dataclasses.MISSING and name != "timing_s":
                assert q.default == p.default, name
        assert not hasattr(cls, "__post_init__")
        n_req = sum(f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                    for f in dataclasses.fields(cls))
        for k in range(n_req, len(args) + 1):
            a, b = cls(*args[:k]), ref(*args[:k])
            assert dataclasses.astuple(a) == dataclasses.astuple(b), (cls.__name__, k)
            kw = {f.name: v for f, v in zip(dataclasses.fields(cls), args[:k])}
            assert dataclasses.astuple(cls(**kw)) == dataclasses.astuple(b)
        with pytest.raises(dataclasses.FrozenInstanceError):
            cls(*args).ok = False
    d1, d2 = Decision("accepted", "a", None, (), 0.0), Decision("accepted", "a", None, (), 0.0)
    assert d1.timing_s == {} and d1.timing_s is not d2.timing_s and d1 == d2
