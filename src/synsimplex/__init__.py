"""Synergistic Simplex runtime assurance for autonomous-vehicle obstacle detection.

Subpackages (see docs/design.md):
  core/          domain-agnostic assurance (Algorithm 1, fault graphs) — imports no AV or LiDAR code
  lidar/         verifiable LiDAR perception (range image, ground removal, depth clustering, detectability)
  safety/        the AV safety layer (braking envelope, coverage, zones, responses, S2M guardrails)
  mission/       a reference ML layer and the MissionLayer protocol
  sim/           closed loop on highway-env
  experiments/   campaigns and reports
  integrations/  gymnasium shield, CARLA agent adapter
"""

from synsimplex.errors import Error

__version__ = "0.1.0"

__all__ = ["Error", "__version__"]
