"""Issue 11 "Done when": SafetyLayer.step driven with arbitrary frames (NaN / inf / empty / sector
blackouts / dropout), ego states, times and proposals (hypothesis) never raises, never returns a
non-finite or out-of-range control, and never returns level "none" while the braking corridor is
not observed (the frame generator knows which frames leave it unobserved)."""

from __future__ import annotations

import functools
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synsimplex.lidar.io import PointCloud
from synsimplex.lidar.raycast import ground_box, simulate
from synsimplex.lidar.sensors import get_sensor
from synsimplex.mission.types import Control, EgoState, Proposal
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from tests.safety.helpers import lanes, straight_plan

SPEC = get_sensor("hdl32")


@functools.lru_cache(maxsize=1)
def healthy_cloud() -> PointCloud:
    return simulate(SPEC, [ground_box(SPEC.mount_height_m, 45.0, 0.0, 4.5, 1.8, 1.5)])


def forged(throttle: float) -> Control:
    c = Control()
    object.__setattr__(c, "throttle", throttle)
    return c


def make_frame(kind: str, param: float, seed: int):
    """(frame, observed): the frame of this kind and whether it lets the layer see the corridor."""
    base = healthy_cloud()
    n = len(base.xyz)
    if kind == "none":
        return None, None
    if kind == "healthy":
        return base, True
    if kind in ("nan", "inf", "origin"):
        fill = {"nan": np.nan, "inf": np.inf, "origin": 0.0}[kind]
        return PointCloud(np.full((n, 3), fill, dtype=np.float32)), False
    if kind == "empty":
        return PointCloud(np.zeros((0, 3), dtype=np.float32)), False
    xyz = base.xyz.copy()
    if kind == "blackout":  # the front sector |azimuth| <= param·30° (>= 6°) is dark
        az = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
        xyz[np.abs(az) <= 6.0 + 24.0 * param] = np.nan
    else:  # dropout: a share 0.5..0.99 of the returns lost
        rng = np.random.default_rng(seed)
        xyz[rng.random(n) < 0.5 + 0.49 * param] = np.nan
    return PointCloud(xyz, ring=base.ring, ring_order=base.ring_order), False


numbers = st.one_of(st.floats(-5.0, 30.0), st.sampled_from([math.nan, math.inf, -math.inf]))
frames = st.tuples(st.sampled_from(["none", "healthy", "healthy", "nan", "inf", "origin", "empty", "blackout", "dropout"]),
                   st.floats(0.0, 1.0), st.integers(0, 1000))
proposals = st.sampled_from(["ok", "ok", "none", "control-none", "nan-throttle", "not-a-proposal", "big-throttle"])
steps = st.lists(st.tuples(frames, st.one_of(st.floats(0.0, 0.2), st.just(math.nan), st.just(-0.5)), numbers, proposals,
                           st.floats(-3.0, 3.0)),
                 min_size=1, max_size=4)


def make_proposal(kind: str):
    plan = straight_plan(12.0)
    return {
        "ok": Proposal(control=Control(throttle=0.4), plan=plan, lanes=lanes()),
        "none": None,
        "control-none": Proposal(control=None, plan=plan),  # type: ignore[arg-type]
        "nan-throttle": Proposal(control=forged(math.nan), plan=plan),
        "big-throttle": Proposal(control=forged(3.0), plan=plan),
        "not-a-proposal": {"throttle": 1.0},
    }[kind]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arch=st.sampled_from(["ps", "ss-m2s", "ss-s2m", "ss"]), seq=steps)
def test_step_never_raises_never_invalid_never_none_when_blind(arch, seq):
    lay = SafetyLayer(SPEC, SafetyConfig.for_architecture(arch), clock=None)
    t: float | None = None  # the layer's clock: the last valid tick time
    blind = True  # until a healthy frame: nothing observed
    for (kind, param, seed), dt, speed, prop, y in seq:
        frame, observed = make_frame(kind, param, seed)
        t_s = (t or 0.0) + dt
        ego = EgoState(x_m=0.0, y_m=y, heading_rad=0.0, speed_mps=speed, lane_index=1)
        out = lay.step(t_s, frame, ego, make_proposal(prop), lambda g: None)
        c = out.control
        assert isinstance(c, Control)
        assert all(math.isfinite(v) for v in (c.throttle, c.brake, c.steer))
        assert 0.0 <= c.throttle <= 1.0 and 0.0 <= c.brake <= 1.0 and -1.0 <= c.steer <= 1.0
        good_tick = math.isfinite(t_s) and (t is None or t_s >= t) and math.isfinite(speed) and speed >= 0.0
        if good_tick and observed is not None:
            blind = not observed
        if blind:
            assert out.level != "none", (kind, out.reason)
        if good_tick:
            t = t_s
