"""The braking zone's speed bound (issue 18; docs/safety.md "Latency chain and brake profile", "The
zone speed"): D_b is evaluated at the most the speed can be when the brake starts to act if this
tick's command passes, v_z = max(v, min(cap, v + (a_max + g)·dt + g·t_d)).

Closed loop of the safety layer and this test's own point-mass vehicle (throttle θ gives θ·a_max, a
constant downhill pull g, no coast, the simulator's brake actuator: dead time, then the ramp), with
an ML layer that floors the throttle straight at a parked car. The frames are current at every tick
and the fake detector takes no time, so the harness's latency chain is exactly control period + dead
time: τ is configured that way (frame age and detection deadline 0), which leaves the zone test no
slack from those two terms. The car starts just outside the zone at the current speed. The layer
stops clear; the mutant that evaluates D_b at the current speed accepts one more full-throttle tick
and hits the car. (After the latched brake releases at standstill the ML creeps towards the car at
full throttle again: the low-speed edge of the same zone, within the same 10 s.)"""

from __future__ import annotations

import math

import pytest

import synsimplex.safety.assessment as assessment_module
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control
from synsimplex.safety.braking import braking_distance
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from synsimplex.sim.vehicle import BrakeActuator, clip_profile, integrate_profile
from synsimplex.sim.world_config import VehicleParams
from tests.safety.helpers import CLOUD, FakeDetector, car, ego_state, proposal, straight_plan

SPEC = get_sensor("apollo-32")
DT, DEAD, RAMP, A, A_MAX, OVERHANG = 0.05, 0.1, 0.2, 7.0, 3.0, 2.4
TAU = DT + DEAD  # the harness's chain: current frames, a detector that takes no time


def config(grade: float) -> SafetyConfig:
    # (no frame-age term: the switch the no-frame-latency mutant uses, correct here — the frames are current)
    return SafetyConfig(speed_cap_mps=40.0, h_min_m=None, latency_includes_frame_age=False, detection_deadline_s=0.0,
                        control_period_s=DT, actuator_dead_time_s=DEAD, brake_ramp_s=RAMP, a_brake_mps2=A,
                        max_accel_mps2=A_MAX, adjust_scale=1.0, adjust_offset_m=0.0, road_grade_max=grade,
                        road_relative_grade_max=0.0, road_pitch_tolerance_deg=0.0)


def least_gap(v0: float, grade: float, outside_m: float) -> float:
    """Closed loop for 10 s; the car's rear face starts ``outside_m`` beyond the zone edge at
    the current speed (adjust = identity). Returns the least gap front bumper → car (m, < 0: contact)."""
    g = 9.80665 * math.sin(math.atan(grade))
    x_car = braking_distance(v0, A, TAU, RAMP, downhill_mps2=g) + OVERHANG + outside_m  # from the sensor at x = 0
    vp = VehicleParams(coast_decel_mps2=0.0, max_accel_mps2=A_MAX, brake_decel_mps2=A, brake_dead_time_s=DEAD,
                       brake_ramp_s=RAMP)
    brake = BrakeActuator(vp)
    det = FakeDetector([])
    lay = SafetyLayer(SPEC, config(grade), detector=det, clock=None)
    x, v, t, gap = 0.0, v0, 0.0, math.inf
    for _ in range(200):  # 10 s: the stop, and the ML's full-throttle creep back after the release at standstill
        det.footprints = [car(x_car - x)]
        c = lay.step(t, CLOUD, ego_state(v, x=x), proposal(control=Control(throttle=1.0), plan=straight_plan(35.0))).control
        drive_a = c.throttle * vp.max_accel_mps2 + g
        points = clip_profile([(tt, drive_a - d) for tt, d in brake.profile(c.brake, t, DT)],
                              -vp.brake_decel_mps2 + g, vp.max_accel_mps2 + g)
        dist, v = integrate_profile(v, points)
        x, t = x + dist, t + DT
        gap = min(gap, x_car - x - OVERHANG)
    return gap


CASES = [(v0, grade) for v0 in (8.0, 14.0, 20.0) for grade in (0.0, 0.06)]


@pytest.mark.parametrize("v0,grade", CASES)
@pytest.mark.parametrize("outside_m", [0.01, 0.2])
def test_full_throttle_just_outside_the_zone_stops_clear(v0, grade, outside_m):
    assert least_gap(v0, grade, outside_m) > 0.0


@pytest.mark.parametrize("v0,grade", CASES)
def test_mutant_zone_at_the_current_speed_hits_the_car(monkeypatch, v0, grade):
    """Mutant: D_b at the current speed (no rise). The car 1 cm outside its zone is not critical, so
    the ML's full throttle passes for one more tick; the stop from the higher speed is ≈ v·Δv/a longer
    than the gap left (Δv = (a_max + g)·dt + g·t_d: 0.15 m/s flat, 0.24 m/s on 6 %)."""
    monkeypatch.setattr(assessment_module, "zone_speed_mps", lambda v, cap, rise: v)
    assert least_gap(v0, grade, 0.01) < 0.0
