"""The stack's config copies (issue 19, loop10: ``merge_config`` and the defaults without
``copy.deepcopy``'s per-node machinery) against ``copy.deepcopy`` itself.

Oracle: ``copy.deepcopy``: the copy must be equal to it (types included, by ``repr``) and, like
it, share no mutable part with the original (every list/dict/set in the copy is a new object).
Mutants caught (each tried by hand): lists treated as atoms, tuples shared whatever they hold,
nested dicts copied one level only."""

from __future__ import annotations

import copy

from hypothesis import given, settings
from hypothesis import strategies as st

from synsimplex.mission.stack import ReferenceStack, _copy_config, merge_config

_atoms = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False), st.text(max_size=3))
_trees = st.recursive(
    _atoms,
    lambda kids: st.one_of(st.lists(kids, max_size=3), st.tuples(kids, kids), st.dictionaries(st.text(max_size=3), kids,
                                                                                             max_size=3)),
    max_leaves=12)


def _mutables(value, out):
    if isinstance(value, (list, dict, set)):
        out.append(value)
    if isinstance(value, dict):
        for v in value.values():
            _mutables(v, out)
    elif isinstance(value, (list, tuple, set)):
        for v in value:
            _mutables(v, out)
    return out


@settings(max_examples=300, deadline=None)
@given(tree=st.dictionaries(st.text(max_size=3), _trees, max_size=4))
def test_copy_is_deepcopy_and_shares_nothing_mutable(tree):
    got = _copy_config(tree)
    assert repr(got) == repr(copy.deepcopy(tree))
    originals = {id(m) for m in _mutables(tree, [])}
    assert not any(id(m) in originals for m in _mutables(got, []))


def test_defaults_are_fresh_and_merges_do_not_alias_their_inputs():
    a, b = ReferenceStack.default_config(), ReferenceStack.default_config()
    assert a == b and a is not b and a["planner"] is not b["planner"]
    a["planner"]["cruise_speed_mps"] = -1.0
    assert ReferenceStack.default_config()["planner"]["cruise_speed_mps"] == b["planner"]["cruise_speed_mps"]
    base = {"planner": {"times": [1.0, 2.0]}, "x": 1}
    merged = merge_config(base, {"x": 2})
    merged["planner"]["times"].append(3.0)
    assert base == {"planner": {"times": [1.0, 2.0]}, "x": 1} and merged["x"] == 2
