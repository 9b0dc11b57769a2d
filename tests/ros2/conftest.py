"""DDS on the loopback interface only, one ROS_DOMAIN_ID per test (parallel workers do not
cross-talk), and the nuScenes sweep as a PointCloud2 (CC BY-NC-SA, non-commercial)."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

_counter = itertools.count()
LOOPBACK_XML = """<CycloneDDS><Domain id="any"><General><Interfaces>
<NetworkInterface name="lo" /></Interfaces><AllowMulticast>spdp</AllowMulticast></General>
<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"""


def unique_domain() -> int:
    """A domain id in 1..230 from the pytest-xdist worker and a counter (ROS 2 allows 0..232)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    w = int(worker[2:]) if worker[2:].isdigit() else 0
    return 1 + (w * 37 + (os.getpid() % 7) * 13 + next(_counter)) % 230


@pytest.fixture()
def dds_env(tmp_path: Path, monkeypatch) -> int:
    """CYCLONEDDS_URI restricted to loopback, a fresh ROS_DOMAIN_ID; returns the domain id."""
    cfg = tmp_path / "cyclonedds.xml"
    cfg.write_text(LOOPBACK_XML)
    domain = unique_domain()
    monkeypatch.setenv("CYCLONEDDS_URI", cfg.as_uri())
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    return domain


@pytest.fixture(scope="session")
def nuscenes_cloud_msg(shared_data: Path):
    from synsimplex.lidar.io import read_points
    from synsimplex.ros2.cloud import cloud_message

    return cloud_message(read_points(shared_data / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"), 5, 7)
