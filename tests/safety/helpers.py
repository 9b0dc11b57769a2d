"""Synthetic inputs for the safety-layer tests (no simulator)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Polygon, box

from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control, DetectedObject, EgoState, LaneEstimate, Plan, Proposal, as_polyline
from synsimplex.safety.layer import SafetyConfig, SafetyLayer

LANE_W = 3.5


@dataclass(frozen=True)
class FakeObstacle:
    footprint: Polygon
    z_max_m: float = -0.3
    n_points: int = 40
    label: int = 1


@dataclass
class FakeDetection:
    obstacles: list


@dataclass
class FakeDetector:
    """Returns the given footprints (ego frame at the frame's time) for every cloud."""

    footprints: list = field(default_factory=list)
    calls: int = 0

    def detect(self, cloud):
        self.calls += 1
        return FakeDetection([FakeObstacle(fp, label=i + 1) for i, fp in enumerate(self.footprints)])


CLOUD = object()  # any non-None value is "a new frame" for a fake detector


def car(x: float, y: float = 0.0, length: float = 4.5, width: float = 1.8) -> Polygon:
    """A car footprint whose rear face is at x (ego frame), centred at lateral y."""
    return box(x, y - width / 2, x + length, y + width / 2)


def lanes(n: int = 3, ego: int = 1, x0: float = -10.0, x1: float = 150.0, shift: float = 0.0) -> LaneEstimate:
    top = LANE_W / 2 + ego * LANE_W + shift
    return LaneEstimate(boundaries=tuple(((x0, top - i * LANE_W), (x1, top - i * LANE_W)) for i in range(n + 1)), ego_lane=ego)


def ego_state(speed: float = 15.0, x: float = 0.0, y: float = 0.0, heading: float = 0.0, lane: int = 1) -> EgoState:
    return EgoState(x_m=x, y_m=y, heading_rad=heading, speed_mps=speed, lane_index=lane)


def straight_plan(speed: float = 15.0, lane: int = 1, length: float = 80.0) -> Plan:
    return Plan(target_speed_mps=speed, target_lane=lane, path=((0.0, 0.0), (length, 0.0)))


def lane_change_plan(speed: float = 12.0, dy: float = LANE_W, lane: int = 0, start: float = 1.0, length: float = 14.0) -> Plan:
    xs = np.linspace(0.0, 100.0, 201)
    s = np.clip((xs - start) / length, 0.0, 1.0)
    ys = dy * (3 * s**2 - 2 * s**3)
    return Plan(target_speed_mps=speed, target_lane=lane, path=tuple(zip(xs.tolist(), ys.tolist())))


def proposal(
    control: Control = Control(throttle=0.4),
    plan: Plan | None = None,
    detections: tuple = (),
    lane_estimate: LaneEstimate | None = None,
) -> Proposal:
    dets = tuple(DetectedObject(footprint=as_polyline(np.asarray(p.exterior.coords)[:-1])) for p in detections)
    return Proposal(control=control, plan=plan or straight_plan(), detections=dets, lanes=lane_estimate or lanes())


#: gravity on the default road model's steepest downhill (6 %), m/s², and the defaults of the speed
#: rise the braking zone allows before the brake acts (full throttle 3.0 m/s² + the pull over one
#: 0.05 s control period, the pull over the 0.1 s dead time): an independent restatement
G_DOWN_DEFAULT = 9.80665 * math.sin(math.atan(0.06))
RISE_DEFAULT = (3.0 + G_DOWN_DEFAULT) * 0.05 + G_DOWN_DEFAULT * 0.1


def critical_distance(speed: float, tau: float = 0.27, a: float = 7.0, overhang: float = 2.4, ramp: float = 0.2,
                      g: float = G_DOWN_DEFAULT, rise: float | None = None) -> float:
    """Largest closest-point distance (m) at which an obstacle is critical, for the default latency
    chain at 10 Hz (tau = 0.1 frame age + 0.02 detection + 0.05 control + 0.1 dead time), a 0.2 s
    brake ramp and the downhill pull g (m/s²) through it, at the zone speed v + rise (m/s; default:
    the default config's, from g): D_b = v tau + v T + g T^2/2 − a T^2/6 + v1^2/(2(a − g)),
    v1 = v + g T − a T/2 (stop after the ramp; g = 0: v tau + v^2/(2a) + v T/2 − a T^2/24)."""
    if rise is None:
        rise = (3.0 + g) * 0.05 + g * 0.1
    v = speed + rise
    v1 = v + g * ramp - a * ramp / 2
    assert v1 >= 0
    d_b = v * tau + v * ramp + g * ramp**2 / 2 - a * ramp**2 / 6 + v1**2 / (2 * (a - g))
    return (d_b + overhang + 0.1) / 0.95


assert math.isfinite(critical_distance(15.0))


def rotated_box(x: float, y: float, length: float, width: float, angle_rad: float) -> Polygon:
    """A length × width footprint whose rear face is at x, centred at lateral y, turned by
    ``angle_rad`` about its centroid (ego frame, m)."""
    import shapely.affinity

    return shapely.affinity.rotate(box(x, y - width / 2, x + length, y + width / 2), angle_rad, origin="centroid",
                                   use_radians=True)


def footprint_lists(max_size: int = 5):
    """Hypothesis: lists of 1..max_size rotated footprints 0.05-6 m long, 0.05-3 m wide, within
    -20..90 m ahead and ±12 m aside (the keep-out tests' obstacles)."""
    from hypothesis import strategies as st

    one = st.builds(rotated_box, st.floats(-20.0, 90.0), st.floats(-12.0, 12.0), st.floats(0.05, 6.0),
                    st.floats(0.05, 3.0), st.floats(-math.pi, math.pi))
    return st.lists(one, min_size=1, max_size=max_size)


SPEC = get_sensor("apollo-32")  # 10 Hz: tau = 0.1 + 0.02 + 0.05 + 0.1 s, brake ramp 0.2 s
FAST_CAP = 40.0  # a speed cap far above the test speeds, with h_min_m=None (the cap has its own tests)


def fake_layer(arch: str = "ps", footprints=(), **overrides) -> SafetyLayer:
    """A layer of ``arch`` on SPEC whose detector returns ``footprints`` (FakeDetector), with the
    user cap FAST_CAP alone (a user cap can only lower v_max_safe; h_min_m=None)."""
    overrides.setdefault("speed_cap_mps", FAST_CAP)
    overrides.setdefault("h_min_m", None)
    return SafetyLayer(SPEC, SafetyConfig.for_architecture(arch, **overrides), detector=FakeDetector(list(footprints)), clock=None)
