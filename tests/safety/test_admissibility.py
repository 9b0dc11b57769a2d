"""M2S admissibility of the safety layer's lane use (paper Theorem 2; docs/design.md "Zones").

1. The reference stack's fault graph says lane detection is independent of the obstacle
   detector, so its use by the safety layer is admissible (and PS = SS when only the obstacle
   detector is faulty).
2. The layer's zoning reads only ``Proposal.lanes`` (the admissible input): the zone policy
   receives the verified footprints and the lanes, never the ML detections, and the zones do not
   change when the detections change (coverage, which decides *seen* as in PS, may read them).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from synsimplex.core.faultgraph import AutonomyGraph
from synsimplex.lidar.sensors import get_sensor
from synsimplex.safety.layer import SafetyConfig, SafetyLayer
from synsimplex.safety.zones import LaneZones
from tests.safety.helpers import CLOUD, FakeDetector, car, ego_state, lanes, proposal

GRAPH = Path(__file__).resolve().parents[2] / "examples" / "graphs" / "reference-stack.yaml"


def test_reference_stack_lane_use_is_admissible():
    g = AutonomyGraph.from_yaml(GRAPH)
    assert g.covered == "obstacles" and g.monitor == "safety"
    assert "lanes" in g.m2s
    assert g.classify()["lanes"] == "independent"
    verdict = g.verdicts()["lanes"]
    assert verdict.admissible, verdict.reason
    assert g.check().exit_code == 0
    # region 1 of the paper's Venn diagram: only the obstacle detector faulty (lanes correct):
    # the ML stack fails, PS and SS (with the lane input) both keep the sink fault-free
    report = g.check({"obstacles": 1, "lanes": 0})
    assert report.risk["ml"].p > 0.5
    assert report.risk["ps"].p == pytest.approx(0.0)
    assert report.risk["ss"].p == pytest.approx(0.0)
    # Theorem 4 ordering without evidence: PS <= SS <= ML
    r = g.check().risk
    assert r["ps"].p <= r["ss"].p <= r["ml"].p


def test_inadmissible_variant_is_caught():
    """Control: if lanes depended on the obstacle detector, the same check must fail."""
    g = AutonomyGraph.from_yaml(GRAPH)
    data = g.to_dict()
    data["edges"] = list(data["edges"]) + [{"from": "obstacles", "to": "lanes", "f": 0.5}]
    bad = AutonomyGraph.from_dict(data)
    assert not bad.verdicts()["lanes"].admissible


class SpyZones(LaneZones):
    """LaneZones that records what it is given."""

    def __init__(self):
        super().__init__()
        object.__setattr__(self, "seen", [])

    def classify(self, footprints, lanes):
        self.seen.append((list(footprints), lanes))
        return super().classify(footprints, lanes)


def _layer(arch: str, footprints, policy=None):
    return SafetyLayer(
        get_sensor("apollo-32"),
        SafetyConfig.for_architecture(arch, speed_cap_mps=40.0, h_min_m=None),
        detector=FakeDetector(list(footprints)),
        zone_policy=policy,
        clock=None,
    )


def test_zoning_reads_only_the_lanes():
    fps = [car(12.0, y=3.5), car(10.0, y=8.0)]
    spy = SpyZones()
    lay = _layer("ss-m2s", fps, spy)
    elsewhere = car(40.0, y=-7.0)  # an ML detection that covers nothing
    p = proposal(detections=(elsewhere,))
    lay.step(0.0, CLOUD, ego_state(15.0), p)
    (got_fps, got_lanes), = spy.seen
    assert got_lanes is p.lanes
    assert [g.equals(f) for g, f in zip(got_fps, fps)] == [True, True]
    assert not any(g.equals(elsewhere) for g in got_fps)


def test_zones_invariant_to_detections_and_follow_lanes():
    fps = [car(12.0, y=3.5), car(10.0, y=8.0), car(20.0)]
    decoys = [(), (car(60.0, y=-7.0),), (car(60.0, y=-7.0), car(70.0, y=9.0))]
    zones = []
    for dets in decoys:
        out = _layer("ss-m2s", fps).step(0.0, CLOUD, ego_state(15.0), proposal(detections=dets))
        zones.append(out.zones.zones)
    assert zones[0] == zones[1] == zones[2] == (2, 3, 1)
    # moving the lane estimate (not the detections) changes the zones
    shifted = lanes(shift=0.9)  # lanes 0.9 m further left: the ego lane now reaches y = 2.65 m
    out = _layer("ss-m2s", fps).step(0.0, CLOUD, ego_state(15.0), proposal(lane_estimate=shifted))
    assert out.zones.lanes_used and out.zones.zones == (1, 3, 1)


@pytest.mark.parametrize("arch", ["ps", "ss-s2m"])
def test_no_lanes_used_without_m2s(arch):
    spy = SpyZones()
    lay = _layer(arch, [car(12.0, y=3.5)], spy)
    assert lay.zone_policy is spy
    lay.step(0.0, CLOUD, ego_state(15.0), proposal())
    assert spy.seen[0][1] is None  # the lanes are not handed over without M2S
