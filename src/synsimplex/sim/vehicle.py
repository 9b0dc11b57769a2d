"""The ego's vehicle and actuator model (docs/simulator.md "Vehicle model", "Brake actuator").

Vehicle model: highway-env's bicycle (slip angle ``beta = atan(tan(delta) / 2)``, yaw rate
``v sin(beta) / (L / 2)``) with the longitudinal motion integrated *exactly* for the tick's constant
acceleration and clamped at standstill. highway-env's own ``Vehicle.step`` uses explicit Euler
(position with the speed before the update) which lengthens every braking distance by about
``v * dt / 2`` (0.5 m at 20 m/s and dt = 0.05 s) and lets the speed go negative — both would make the
safety layer's stopping-distance guarantee untestable, hence the override in :class:`EgoVehicle`.

Actuators: ``a = throttle * max_accel_mps2 - d_brake(t) - coast_decel_mps2`` clipped to
``[-brake_decel_mps2, max_accel_mps2]`` (the coast term — engine braking, rolling resistance and drag
lumped into a constant — acts only while moving); full brake gives at most the guaranteed
deceleration ``a_brake`` the safety layer assumes, never more. The brake is not ideal
(:class:`BrakeActuator`, issue 10.2): after a brake command from a released brake nothing happens
for ``brake_dead_time_s``, then the brake deceleration ``d_brake`` rises linearly (jerk-limited, at
``brake_decel_mps2 / brake_ramp_s``) to the commanded ``brake * brake_decel_mps2``; a release (a
lower command) takes effect at once, and a new application after a full release pays the dead time
again. Within a tick the deceleration profile is piecewise linear and integrated exactly
(:func:`clip_profile`, :func:`integrate_profile`).

Road grade (``WorldConfig.road_grade``, docs/simulator.md "Road grade and sensor pitch"): gravity
adds the constant ``-g·sin(atan(grade))`` (g = lidar/road_model.py ``GRAVITY_MPS2``, the constant
the safety layer's road model uses) to the actuator's clipped acceleration, so a tick's
acceleration stays piecewise linear and its integration exact. The standstill clamp stays: a
stopped car on a downhill moves only when the pull exceeds what the brake (and the clipped
actuator) holds, and never rolls backwards uphill.
"""

from __future__ import annotations

import math

import numpy as np

from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from synsimplex.lidar.road_model import GRAVITY_MPS2
from synsimplex.sim.world_config import VehicleParams


def gravity_acceleration_mps2(grade: float) -> float:
    """Longitudinal acceleration gravity gives on a road of ``grade`` (Δz/Δx along the direction
    of travel, negative = downhill), m/s²: −g·sin(atan(grade)) (docs/simulator.md "Road grade and
    sensor pitch"; the downhill loss of lidar/road_model.py ``RoadModel.downhill_decel_loss_mps2``)."""
    return -GRAVITY_MPS2 * math.sin(math.atan(float(grade)))


def tick_acceleration(vp: VehicleParams, drive_mps2: float, brake: list[tuple[float, float]], speed_mps: float,
                      gravity_mps2: float = 0.0) -> tuple[float, list[tuple[float, float]] | None]:
    """The ego's longitudinal acceleration over one tick: ``(a, None)`` for a constant one (the
    brake constant over the tick: released or fully built up), else ``(a at the tick start,
    breakpoints)`` of the piecewise-linear profile. The actuator's part (throttle ``drive_mps2``
    minus the brake profile ``brake`` minus the coast while moving) is clipped to the vehicle's
    capability, then gravity's constant ``gravity_mps2`` is added (0: exactly the flat road's
    arithmetic, not even a ``+ 0.0``)."""
    if all(d == brake[0][1] for _, d in brake):
        # a constant brake over the tick (released, or fully built up): the ideal-brake arithmetic
        a = vp.total_acceleration(drive_mps2 - brake[0][1], speed_mps)
        return (a + gravity_mps2 if gravity_mps2 != 0.0 else a), None
    coast = vp.coast_decel_mps2 if speed_mps > 0.0 else 0.0
    profile = clip_profile([(t, drive_mps2 - d - coast) for t, d in brake], -vp.brake_decel_mps2, vp.max_accel_mps2)
    if gravity_mps2 != 0.0:
        profile = [(t, a + gravity_mps2) for t, a in profile]
    return profile[0][1], profile


class BrakeActuator:
    """The brake's state: dead time, then a linear ramp of deceleration (docs/simulator.md "Brake actuator"; issue 10.2).

    ``profile(brake, t_s, dt_s)`` takes the brake command (0..1) held over ``[t_s, t_s + dt_s)`` and
    returns the brake deceleration over that tick as breakpoints ``[(t_rel, d), ...]`` (s from the
    tick start, m/s²; linear in between, ``t_rel`` from 0 to ``dt_s``), advancing the state.

    Release: a command below the delivered deceleration takes effect at once (the model never
    brakes harder than commanded, so it never helps the safety layer's guarantee), and a command of
    0 releases the brake fully: the next application waits the dead time again.
    """

    def __init__(self, params: VehicleParams) -> None:
        self.decel_max = float(params.brake_decel_mps2)
        self.dead_s = float(params.brake_dead_time_s)
        self.rate = math.inf if params.brake_ramp_s == 0.0 else self.decel_max / float(params.brake_ramp_s)
        self.decel_mps2 = 0.0  # delivered brake deceleration at the tick start, m/s²
        self.onset_t_s: float | None = None  # when the pressure build-up starts (after the dead time), s

    def profile(self, brake: float, t_s: float, dt_s: float) -> list[tuple[float, float]]:
        target = min(max(float(brake), 0.0), 1.0) * self.decel_max
        if target <= 0.0:
            self.decel_mps2, self.onset_t_s = 0.0, None
            return [(0.0, 0.0), (dt_s, 0.0)]
        if target <= self.decel_mps2:  # release to a lower command, or hold: at once
            self.decel_mps2 = target
            return [(0.0, target), (dt_s, target)]
        if self.decel_mps2 == 0.0 and self.onset_t_s is None:
            self.onset_t_s = t_s + self.dead_s  # a fresh application: the dead time starts now
        start = 0.0 if self.decel_mps2 > 0.0 else max(0.0, self.onset_t_s - t_s)
        points = [(0.0, self.decel_mps2)]
        if start >= dt_s:  # still dead over the whole tick
            points.append((dt_s, self.decel_mps2))
            return points
        if start > 0.0:
            points.append((start, self.decel_mps2))
        t_full = start + (target - self.decel_mps2) / self.rate
        if t_full <= 0.0:  # no dead time and no ramp: the ideal brake
            self.decel_mps2 = target
            return [(0.0, target), (dt_s, target)]
        if t_full < dt_s:
            points += [(t_full, target), (dt_s, target)]
            self.decel_mps2 = target
        else:
            self.decel_mps2 = self.decel_mps2 + self.rate * (dt_s - start)
            points.append((dt_s, self.decel_mps2))
        return points


def clip_profile(points: list[tuple[float, float]], lo: float, hi: float) -> list[tuple[float, float]]:
    """A piecewise-linear function (breakpoints ``[(t, y), ...]``, t non-decreasing) clipped to
    [lo, hi], with breakpoints added where a piece crosses a bound."""
    out = [(points[0][0], min(max(points[0][1], lo), hi))]
    for (t0, y0), (t1, y1) in zip(points, points[1:]):
        for bound in (lo, hi):
            if t1 > t0 and (y0 - bound) * (y1 - bound) < 0.0:
                tc = t0 + (bound - y0) / (y1 - y0) * (t1 - t0)
                out.append((tc, bound))
        out.append((t1, min(max(y1, lo), hi)))
    out.sort(key=lambda p: p[0])  # the crossings of one piece lie inside it: a stable sort keeps jumps in order
    return out


def integrate_profile(v0_mps: float, points: list[tuple[float, float]]) -> tuple[float, float]:
    """Exact distance (m) and end speed (m/s) under a piecewise-linear acceleration (breakpoints
    ``[(t_s, a_mps2), ...]``), from ``v0_mps``, stopping at standstill (no reversing)."""
    v, x = float(v0_mps), 0.0
    for (t0, a0), (t1, a1) in zip(points, points[1:]):
        h = t1 - t0
        if h <= 0.0:
            continue
        j = (a1 - a0) / h
        v_end = v + a0 * h + 0.5 * j * h * h
        if v_end < 0.0 or (v <= 0.0 and a0 <= 0.0):
            tau = _first_stop(v, a0, j, h)
            x += v * tau + 0.5 * a0 * tau * tau + j * tau ** 3 / 6.0
            if a1 <= 0.0:  # the acceleration never rises within a tick (the brake only builds up)
                return x, 0.0
            v = 0.0
            continue
        x += v * h + 0.5 * a0 * h * h + j * h ** 3 / 6.0
        v = v_end
    return x, max(v, 0.0)


def _first_stop(v: float, a0: float, j: float, h: float) -> float:
    """First time in [0, h] (s) at which v + a0 t + j t²/2 reaches 0 (h if none); from standstill
    (v <= 0) 0, unless the acceleration starts positive and falls (a car pulled off a standstill
    by gravity while its brake builds up): then the time it is back at rest, −2·a0 / j."""
    if v <= 0.0:
        return min(h, -2.0 * a0 / j) if a0 > 0.0 and j < 0.0 else 0.0
    if abs(j) < 1e-12:
        return min(h, v / -a0) if a0 < 0.0 else h
    disc = a0 * a0 - 2.0 * j * v
    if disc < 0.0:
        return h
    roots = [r for r in ((-a0 - math.sqrt(disc)) / j, (-a0 + math.sqrt(disc)) / j) if 0.0 <= r <= h]
    return min(roots) if roots else h


class EgoVehicle(Vehicle):
    """highway-env's kinematic bicycle with exact longitudinal integration and no reversing.

    The action is highway-env's ``{"acceleration": m/s², "steering": rad}`` (highway-env frame:
    + steering = to the right). The module docstring says why ``step`` is overridden.
    """

    def __init__(self, road: Road, position, heading: float, speed: float, *, length_m: float, width_m: float,
                 max_speed_mps: float, lane_width_m: float, n_lanes: int) -> None:
        self.LENGTH = float(length_m)
        self.WIDTH = float(width_m)
        self.MAX_SPEED = float(max_speed_mps)
        self._lane_width = float(lane_width_m)
        self._n_lanes = int(n_lanes)
        super().__init__(road, position, heading, speed)
        self.diagonal = math.hypot(self.LENGTH, self.WIDTH)
        self.color = (50, 200, 0)
        self.last_accel_mps2 = 0.0

    #: the tick's acceleration as breakpoints [(t_rel_s, a_mps2), ...] (linear in between) while
    #: the brake builds up, else None (constant ``action["acceleration"]``); set by ``World.apply``
    accel_profile: list[tuple[float, float]] | None = None

    def step(self, dt: float) -> None:
        a = float(self.action["acceleration"])
        delta = float(self.action["steering"])
        v0 = float(self.speed)
        if self.accel_profile is not None:
            dist, v1 = integrate_profile(v0, self.accel_profile)
            v1 = min(v1, self.MAX_SPEED)
        else:
            if v0 + a * dt > self.MAX_SPEED:
                a = (self.MAX_SPEED - v0) / dt
            if v0 + a * dt < 0.0:
                # stops within the tick: integrate only until standstill (no reversing)
                t_stop = v0 / -a if a < 0 else 0.0
                dist = v0 * t_stop + 0.5 * a * t_stop * t_stop
                v1 = 0.0
            else:
                dist = v0 * dt + 0.5 * a * dt * dt
                v1 = v0 + a * dt
        beta = math.atan(0.5 * math.tan(delta))
        dpsi = dist * math.sin(beta) / (0.5 * self.LENGTH)
        mid = self.heading + 0.5 * dpsi + beta
        # = position + dist * [cos, sin] element by element (one array instead of three), in
        # Python floats: the same doubles as numpy's scalars, without their per-operation cost
        px, py = self.position.tolist()
        y1 = py + dist * math.sin(mid)
        self.position = np.array([px + dist * math.cos(mid), y1])
        self.heading += dpsi
        self.speed = v1
        self.last_accel_mps2 = (v1 - v0) / dt
        lane = int(math.floor((y1 + 0.5 * self._lane_width) / self._lane_width))
        lane = min(max(lane, 0), self._n_lanes - 1)
        self.lane_index = ("0", "1", lane)
        self.lane = self.road.network.graph["0"]["1"][lane]
