"""Gravity on a graded road (docs/simulator.md "Road grade and sensor pitch"): the ego's
longitudinal motion against closed-form point-mass kinematics, tick by tick."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synsimplex.mission.types import Control
from synsimplex.sim.scenarios import load_scenario
from synsimplex.sim.world import VehicleParams, World, WorldConfig, WorldError

G = 9.80665  # standard gravity, written out: the oracle does not import the code's constant


def _pull(grade: float) -> float:
    """Gravity's acceleration along a road of ``grade`` (m/s², + = forward): −g·Δz/Δs."""
    return -G * grade / math.sqrt(1.0 + grade * grade)


class PointMass:
    """Independent oracle: a point mass under a piecewise-linear acceleration ``pieces`` =
    [(t_start_s, a_start_mps2, jerk_mps3), ...] (the last piece lasts for ever), from ``v0``; at
    standstill it stays while the acceleration is ≤ 0 (the brake / the ground holds it)."""

    def __init__(self, v0: float, pieces: list[tuple[float, float, float]]) -> None:
        self.v0, self.pieces = float(v0), pieces

    def at(self, t: float) -> tuple[float, float]:
        x, v = 0.0, self.v0
        for k, (t0, a0, j) in enumerate(self.pieces):
            t1 = self.pieces[k + 1][0] if k + 1 < len(self.pieces) else math.inf
            if t <= t0:
                break
            h = min(t1, t) - t0
            if h <= 0.0:  # an empty piece (no dead time, no ramp)
                continue
            roots = [r.real for r in np.roots([0.5 * j, a0, v] if j != 0.0 else [a0, v])
                     if abs(r.imag) < 1e-12 and 1e-12 < r.real <= h] if (j != 0.0 or a0 != 0.0) else []
            if v <= 0.0 and a0 <= 0.0 and j <= 0.0:
                roots = [0.0]
            if roots:  # at rest from the first root on, for good: every later piece must hold it
                tau = min(roots)
                x += v * tau + 0.5 * a0 * tau ** 2 + j * tau ** 3 / 6.0
                assert all(a <= 0.0 and jj <= 0.0 for _, a, jj in self.pieces[k + 1:]), "the oracle's car would roll"
                return x, 0.0
            x += v * h + 0.5 * a0 * h * h + j * h ** 3 / 6.0
            v += a0 * h + 0.5 * j * h * h
        return x, v


def _world(grade: float, v0: float, vp: VehicleParams, dt: float = 0.05) -> World:
    return World(WorldConfig(vehicle=vp, dt_s=dt, route_length_m=2000.0, road_grade=grade), ego_lane=1,
                 initial_speed_mps=v0)


def _compare(world: World, oracle: PointMass, control: Control, ticks: int) -> None:
    x0 = world.ego_state().x_m
    for k in range(1, ticks + 1):
        world.apply(control)
        world.step()
        x, v = oracle.at(k * world.config.dt_s)
        e = world.ego_state()
        assert e.speed_mps == pytest.approx(v, abs=1e-9), f"tick {k}"
        assert e.x_m - x0 == pytest.approx(x, abs=1e-8), f"tick {k}"


@pytest.mark.parametrize("grade", [-0.06, -0.03, 0.02, 0.06])
@pytest.mark.parametrize("v0", [3.0, 17.5])
def test_coasting_on_a_grade_is_the_closed_form(grade, v0):
    coast = 0.5
    a = _pull(grade) - coast
    world = _world(grade, v0, VehicleParams(coast_decel_mps2=coast))
    # on a downhill gentler than the coast the car comes to rest and then creeps (next test):
    # compared up to the stop there
    ticks = int(v0 / -a / 0.05) if a < 0.0 < _pull(grade) else 300
    _compare(world, PointMass(v0, [(0.0, a, 0.0)]), Control(), ticks)


def test_coasting_to_rest_on_a_downhill_gentler_than_the_coast_creeps_by_at_most_pull_times_dt():
    """The coast acts only while moving (as on the flat road) and only the brake holds a car at
    rest: on a 3 % downhill (pull 0.294 < coast 0.5 m/s²) a coasting car that has come to rest
    is pulled off again for one tick and coasts back to rest — a creep, speed ≤ pull·dt."""
    grade, dt = -0.03, 0.05
    world = _world(grade, 1.0, VehicleParams(coast_decel_mps2=0.5))
    speeds = []
    for _ in range(200):
        world.apply(Control())
        world.step()
        speeds.append(world.ego_state().speed_mps)
    late = speeds[100:]
    assert max(late) <= _pull(grade) * dt + 1e-12 and max(late) > 0.0


@pytest.mark.parametrize("grade", [-0.06, -0.01, 0.0, 0.05])
@pytest.mark.parametrize("v0, td, tr, dt", [(25.0, 0.1, 0.2, 0.05), (12.3, 0.07, 0.33, 0.02), (0.9, 0.1, 0.2, 0.05),
                                            (19.0, 0.0, 0.0, 0.05)])
def test_full_brake_with_dead_time_and_ramp_on_a_grade_is_the_closed_form(grade, v0, td, tr, dt):
    """Full brake from t = 0: coast only over the dead time, the brake ramp (clipped where coast
    + brake reach a_brake), then −a_brake, gravity added throughout; stops and is held."""
    a_b, c, g = 7.0, 0.5, _pull(grade)
    pieces = [(0.0, g - c, 0.0)]
    if tr > 0.0:
        t_clip = td + tr * (a_b - c) / a_b  # coast + ramp reach the full-brake clip
        pieces += [(td, g - c, -a_b / tr), (t_clip, g - a_b, 0.0)]
    else:
        pieces += [(td, g - a_b, 0.0)]
    vp = VehicleParams(coast_decel_mps2=c, brake_decel_mps2=a_b, brake_dead_time_s=td, brake_ramp_s=tr)
    world = _world(grade, v0, vp, dt)
    _compare(world, PointMass(v0, pieces), Control(brake=1.0), int(round(6.0 / dt)))
    assert world.ego_state().speed_mps == 0.0


def test_a_car_pulled_off_standstill_while_the_brake_builds_up_stops_exactly():
    """From rest on a 6 % downhill with a ramp and no dead time: the pull wins for ~34 ms, the
    brake then stops the car inside the first tick (integrate_profile's exact stop from rest)."""
    grade, a_b, tr = -0.06, 7.0, 0.2
    vp = VehicleParams(coast_decel_mps2=0.5, brake_decel_mps2=a_b, brake_dead_time_s=0.0, brake_ramp_s=tr)
    world = _world(grade, 0.0, vp)
    # coast is off over the first tick (the car starts at rest), the ramp clips at a_brake at tr
    oracle = PointMass(0.0, [(0.0, _pull(grade), -a_b / tr), (tr, _pull(grade) - a_b, 0.0)])
    _compare(world, oracle, Control(brake=1.0), 40)
    assert 0.0 < world.ego_state().x_m - world.start_x_m < 0.01


@pytest.mark.parametrize("brake, holds", [(1.0, True), (0.1, True), (0.05, False), (0.0, False)])
def test_on_a_downhill_the_car_stays_stopped_only_while_the_brake_holds_it(brake, holds):
    """6 % downhill: the pull is 0.587 m/s²; a brake of 0.1 × 7 holds, 0.05 × 7 does not."""
    grade = -0.06
    world = _world(grade, 2.0, VehicleParams())
    for _ in range(40):  # stop with the full brake
        world.apply(Control(brake=1.0))
        world.step()
    assert world.ego_state().speed_mps == 0.0
    x_stop = world.ego_state().x_m
    for _ in range(20):
        world.apply(Control(brake=brake))
        world.step()
    moved = world.ego_state().x_m - x_stop
    if holds:
        assert moved == 0.0 and world.ego_state().speed_mps == 0.0
    else:
        assert moved > 0.0
    if brake == 0.0:  # rolls: the first tick from rest without coast, then pull − coast
        a1, a2 = _pull(grade), _pull(grade) - 0.5
        assert world.ego_state().speed_mps == pytest.approx(0.05 * a1 + 19 * 0.05 * a2, abs=1e-12)


def test_uphill_without_brake_the_car_stops_and_never_rolls_backwards():
    world = _world(0.06, 1.0, VehicleParams())
    xs = []
    for _ in range(60):
        world.apply(Control())
        world.step()
        xs.append(world.ego_state().x_m)
    assert world.ego_state().speed_mps == 0.0
    assert all(b >= a for a, b in zip(xs, xs[1:]))
    assert xs[-1] - world.start_x_m == pytest.approx(1.0 / (2 * (0.5 - _pull(0.06))), abs=1e-9)


def test_the_grade_is_a_scenario_option_and_bad_grades_name_the_field():
    assert load_scenario("exp1_in_lane", {"road.grade": "-0.05"}).world_config().road_grade == -0.05
    assert load_scenario("exp1_in_lane", {}).world_config().road_grade == 0.0
    with pytest.raises(WorldError, match="road_grade"):
        WorldConfig(road_grade=1.0)
    with pytest.raises(Exception, match="grade"):
        load_scenario("exp1_in_lane", {"road.grade": "-1.5"})


def test_closed_loop_on_a_graded_road_with_a_pitched_sensor():
    """Through the runner: the ego under the PS layer on a 5 % downhill with the sensor pitched
    within the road model stops for the parked car and is labelled in the envelope; pitched beyond
    the model the layer's monitor fails safe from the first frame (brake at t = 0) and the run is
    labelled out, with the reason."""
    from synsimplex.sim.runner import run_episode

    base = {"preset": "default", "lidar.sensor": "hdl32", "ego.cruise_speed_mps": "12.0",
            "ego.initial_speed_mps": "12.0", "obstacles.0.height_m": "1.5", "obstacles.0.lateral_offset_m": "0",
            "sim.end_when_passed": "true", "road.grade": "-0.05"}
    inside = run_episode(load_scenario("exp1_in_lane", {**base, "lidar.pitch_deg": "1.6"}), "ps", 0, trace=True)
    assert inside.params["in_envelope"] and inside.params["road_envelope"] == "in"
    assert not inside.collided and inside.end_reason == "stopped"
    assert inside.trace["brake"][0] == 0.0  # a healthy first frame: no brake yet
    beyond = run_episode(load_scenario("exp1_in_lane", {**base, "lidar.pitch_deg": "3.0"}), "ps", 0, trace=True)
    assert not beyond.params["in_envelope"] and "pitch" in beyond.params["road_envelope"]
    assert beyond.trace["brake"][0] == 1.0 and not beyond.collided
