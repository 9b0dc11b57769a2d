"""The recording vehicles' own returns (lidar/vehicles.py, docs/real-data.md "Ego body"): dropped
by horizontal range, never a return ahead of the front bumper; on KITTI they are the 13 "ego body"
obstacles of kitti-000000, which the stated radius removes (the mutant, radius 0, keeps them)."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from synsimplex.experiments import real_data as RD
from synsimplex.lidar.point_cloud import PointCloud, PointCloudError
from synsimplex.lidar.vehicles import KITTI_PASSAT, RECORDING_VEHICLES, RecordingVehicle, drop_self_returns


@settings(max_examples=60, deadline=None)
@given(xyz=arrays(np.float32, st.tuples(st.integers(0, 200), st.just(3)), elements=st.floats(-6, 6, width=32)),
       radius=st.floats(0.0, 5.0))
def test_drops_exactly_the_returns_nearer_than_the_radius(xyz, radius):
    n = xyz.shape[0]
    cloud = PointCloud(xyz=xyz, intensity=np.arange(n, dtype=np.float32), ring=np.arange(n) % 7, ring_order="top_down")
    out = drop_self_returns(cloud, radius)
    rho = np.hypot(xyz[:, 0].astype(np.float64), xyz[:, 1].astype(np.float64))
    keep = rho >= radius
    np.testing.assert_array_equal(out.xyz, xyz[keep])
    np.testing.assert_array_equal(out.intensity, cloud.intensity[keep])  # still aligned
    np.testing.assert_array_equal(out.ring, cloud.ring[keep])
    assert out.ring_order == "top_down"
    # nothing ahead of the front bumper (x >= radius <= front) is ever dropped
    assert np.all(keep[xyz[:, 0].astype(np.float64) >= radius])


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, True, "2.4"])
def test_bad_radius_names_the_field(bad):
    cloud = PointCloud(xyz=np.zeros((3, 3), np.float32))
    with pytest.raises(PointCloudError, match="self_return_m"):
        drop_self_returns(cloud, bad)


def test_a_vehicle_may_not_drop_returns_ahead_of_its_bumper():
    with pytest.raises(PointCloudError, match="front bumper"):
        RecordingVehicle("x", front_m=2.0, self_return_m=2.5, source="test")
    with pytest.raises(PointCloudError, match="front_m"):
        RecordingVehicle("x", front_m=-1.0, self_return_m=0.0, source="test")
    for v in RECORDING_VEHICLES.values():
        assert 0.0 <= v.self_return_m <= v.front_m and v.source


SWEEPS = [s for s in RD.shared_sweeps() if s.name.startswith("kitti")]


@pytest.mark.skipif(len(SWEEPS) < 3, reason="shared KITTI sweeps not present (../shared/data)")
def test_kitti_ego_body_is_not_an_obstacle():
    s = next(s for s in SWEEPS if s.name == "kitti-000000")
    assert s.vehicle is KITTI_PASSAT
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with_body = RD.analyse(s, "noise_aware")
        mutant = RD.analyse(dataclasses.replace(s, vehicle=None), "noise_aware")
    assert with_body.ego_body == 0
    assert mutant.ego_body >= 10  # measured 13: the car's own returns at rho 1.4-2.1 m
    # the unexplained obstacles ahead of the bumper and the recall are unchanged by the rule
    assert with_body.recall == mutant.recall
    ahead = sorted(round(a.distance_m, 3) for a in with_body.alarms)
    assert ahead and min(ahead) > KITTI_PASSAT.front_m
