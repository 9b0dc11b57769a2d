"""The speed cap as an invariant (issue 18.6; docs/safety.md "Speed cap"): closed loop of the
safety layer and an independent point-mass vehicle — throttle θ gives θ·a_max, a constant
downhill acceleration up to the road model's bound, no coasting deceleration, and the
simulator's brake actuator (dead time, then the ramp) — with an ML layer that floors the
throttle towards a target far above the cap. The driven speed never exceeds the cap; the former
limiter (throttle cut, brake only above cap + 0.5 m/s, counting on the simulator's coast) does."""

from __future__ import annotations

import math

import pytest

import synsimplex.safety.layer as layer_module
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from synsimplex.sim.vehicle import BrakeActuator, clip_profile, integrate_profile
from synsimplex.sim.world_config import VehicleParams
from tests.safety.helpers import CLOUD, FakeDetector, ego_state, proposal, straight_plan

SPEC = get_sensor("apollo-32")
DT = 0.05
CAP = 19.083  # the cap of issue 18.6
GRADE_MAX = 0.06  # the SafetyConfig default
G_DOWN_MAX = 9.80665 * math.sin(math.atan(GRADE_MAX))


def former_limit_speed(control, v_mps, plan, governor, margin_mps=0.5, gain=0.25):
    """The mutant: the limiter before issue 18 (throttle 0 above the cap or near it with a plan
    over it; a proportional brake only above cap + 0.5 m/s)."""
    cap = governor.cap_mps
    if control.throttle == 0.0 and control.brake >= 1.0:
        return False, control, ""
    target = plan.target_speed_mps if plan is not None else 0.0
    if not (v_mps > cap or (target > cap and v_mps >= cap - margin_mps)):
        return False, control, ""
    brake = control.brake
    if v_mps > cap + margin_mps:
        brake = max(brake, min(1.0, gain * (v_mps - cap - margin_mps)))
    new = Control(throttle=0.0, brake=brake, steer=control.steer)
    return new != control, new, "mutant"


def drive(v0: float, downhill_mps2: float, seconds: float = 30.0, target: float = 30.0, **config) -> list[float]:
    """Speeds at every tick end of the closed loop (the vehicle model is this test's own: the
    layer's assumptions are not used to move it)."""
    vp = VehicleParams(coast_decel_mps2=0.0)
    brake = BrakeActuator(vp)
    lay = SafetyLayer(SPEC, SafetyConfig(speed_cap_mps=CAP, h_min_m=None, **config), detector=FakeDetector([]),
                      clock=None)
    v, t, speeds = v0, 0.0, []
    for k in range(int(round(seconds / DT))):
        step = lay.step(t, CLOUD if k % 2 == 0 else None, ego_state(v),
                        proposal(control=Control(throttle=1.0), plan=straight_plan(target)))
        c = step.control
        drive_a = c.throttle * vp.max_accel_mps2 + downhill_mps2
        points = clip_profile([(tt, drive_a - d) for tt, d in brake.profile(c.brake, t, DT)],
                              -vp.brake_decel_mps2 + downhill_mps2, vp.max_accel_mps2 + downhill_mps2)
        _dist, v = integrate_profile(v, points)
        t += DT
        speeds.append(v)
    return speeds


#: the governor's brake reserve for the default road model, recomputed: the speed a brake
#: commanded now still gains downhill (dead time 0.1 s, then the 0.2 s ramp to 7 m/s²)
RESERVE = G_DOWN_MAX * 0.1 + G_DOWN_MAX ** 2 * 0.2 / (2 * 7.0)


@pytest.mark.parametrize("target", [CAP, 30.0])
@pytest.mark.parametrize("downhill", [0.0, 0.3, G_DOWN_MAX])
@pytest.mark.parametrize("v0", [10.0, CAP - 0.5, CAP - RESERVE])
def test_driven_speed_never_exceeds_the_cap(downhill, v0, target):
    """From v0 ≤ cap − reserve (the invariant's precondition: no brake can act before the dead
    time is over) the speed at every tick end stays ≤ the cap on every grade within the bound."""
    speeds = drive(v0, downhill, target=target)
    assert max(speeds) <= CAP + 1e-9
    assert max(speeds[-100:]) > CAP - 0.2  # and the governor does not simply stop the car


@pytest.mark.parametrize("target", [CAP, 30.0])
@pytest.mark.parametrize("v0", [CAP - 0.01, CAP])
def test_on_a_flat_road_from_anywhere_at_or_below_the_cap(v0, target):
    assert max(drive(v0, 0.0, target=target)) <= CAP + 1e-9


def test_from_above_the_cap_the_speed_comes_down_and_stays():
    speeds = drive(CAP + 2.0, G_DOWN_MAX)
    assert speeds[0] < CAP + 2.0 + G_DOWN_MAX * DT + 1e-9
    settled = next(k for k, v in enumerate(speeds) if v <= CAP)
    assert settled * DT < 5.0 and max(speeds[settled:]) <= CAP + 1e-9


@pytest.mark.parametrize("downhill", [0.0, G_DOWN_MAX])
def test_mutant_former_limiter_exceeds_the_cap(monkeypatch, downhill):
    """Issue 18.6's case: an ML plan within the cap (19.083 m/s) with throttle 1.0 at 19.073 m/s."""
    monkeypatch.setattr(layer_module, "limit_speed", former_limit_speed)
    speeds = drive(CAP - 0.01, downhill, target=CAP)
    # cap + a_max·dt on a flat road without coast; on a downhill it keeps rising to cap + 0.5 m/s
    assert max(speeds) > CAP + (0.4 if downhill else 0.1)


def test_mutant_layer_assuming_a_flat_road_exceeds_the_cap_downhill():
    """The downhill reserve is what keeps the invariant on a grade: a layer whose road model is flat
    (road_grade_max = 0) driven down the 6 % grade overshoots during the brake's dead time."""
    assert max(drive(CAP - 0.01, G_DOWN_MAX, road_grade_max=0.0)) > CAP + 1e-3
    assert max(drive(CAP - 0.01, 0.0, road_grade_max=0.0)) <= CAP + 1e-9
