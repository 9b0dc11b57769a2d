"""Ver's plan path conversion keeps the array of a tuple path from its first conversion and proves
the path immutable only when the same path object comes back (issue 19, dec10; plan_verifier.py
``_path_array``): a tuple of (x, y) tuples of plain numbers cannot have changed, anything else is
converted again. Mutant tried: the kept array returned without the proof (a tuple of lists changed
between two checks keeps its old points: both tests fail)."""

from __future__ import annotations

from shapely.geometry import box

from synsimplex.safety import plan_verifier as pv
from synsimplex.safety.interface import EgoState, Plan


def test_a_tuple_of_lists_changed_between_checks_is_converted_again():
    path = ([0.0, 0.0], [10.0, 0.0], [20.0, 0.0])  # a tuple, but its points are lists
    plan = Plan(target_speed_mps=5.0, target_lane=0, path=path)
    assert pv._path_array(plan).tolist() == [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]
    path[2][1] = 3.0
    assert pv._path_array(plan).tolist() == [[0.0, 0.0], [10.0, 0.0], [20.0, 3.0]]
    path[1][1] = -1.0
    assert pv._path_array(plan).tolist() == [[0.0, 0.0], [10.0, -1.0], [20.0, 3.0]]


def test_ver_judges_the_changed_path_and_keeps_an_immutable_paths_array():
    """The safety claim: Ver's verdict is that of the path as it is now. A keep-out beside the
    straight path; the path (a tuple of lists) then bends into it: Ver must reject it."""
    ego = EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=10.0)
    keep_out = [box(5.0, 3.0, 6.0, 4.0)]  # (the stopping horizon at 10 m/s: 7.9 m)
    path = ([0.0, 0.0], [10.0, 0.0], [30.0, 0.0])
    plan = Plan(target_speed_mps=10.0, target_lane=0, path=path)
    assert pv.verify_plan(plan, ego, keep_out, 20.0).ok
    path[1][0], path[1][1] = 5.5, 3.5  # through the keep-out
    assert not pv.verify_plan(plan, ego, keep_out, 20.0).ok
    frozen = Plan(target_speed_mps=10.0, target_lane=0, path=((0.0, 0.0), (10.0, 0.0), (30.0, 0)))
    first = pv._path_array(frozen)
    assert pv._path_array(frozen) is first and not first.flags.writeable  # (the fast path has teeth)


def test_a_path_that_does_not_start_at_the_ego_is_not_verifiable():
    """Ver's start check (plan_path) with its (±0, ±0) shortcut (issue 19, dec10): a path from -0.0 or
    within 0.5 m is checked, one from 0.6 m away is rejected with the numpy hypot's gap. Mutant
    tried: the gap always 0 (the shortcut taken for every path): this test fails."""
    ego = EgoState(x_m=0.0, y_m=0.0, heading_rad=0.0, speed_mps=5.0)
    for start, ok in (((-0.0, 0.0), True), ((0.0, -0.0), True), ((0.3, 0.4), True), ((0.36, 0.48), False)):
        plan = Plan(target_speed_mps=5.0, target_lane=0, path=(start, (10.0, 0.0), (30.0, 0.0)))
        check = pv.verify_plan(plan, ego, [box(50.0, 5.0, 51.0, 6.0)], 20.0)
        assert check.ok is ok, (start, check.reason)
        if not ok:
            assert check.reason == "plan path starts 0.60 m from the ego (> 0.5 m): not verifiable"
