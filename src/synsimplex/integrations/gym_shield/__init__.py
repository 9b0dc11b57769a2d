"""A gymnasium wrapper that shields any policy on a highway-env environment with the Synergistic
Simplex safety layer (paper §Application to AVs; docs/integrations.md "Gymnasium shield").

:class:`SynergisticSimplexShield` is in :mod:`.shield` (its module docstring explains the
per-frame filter); the configuration in :mod:`.config`; action validation in :mod:`.actions`;
frames in :mod:`.frames`; the scene (LiDAR, lanes) in :mod:`.scene`; proposals in
:mod:`.proposals`; ``info["shield"]`` in :mod:`.info`; the per-frame hook in :mod:`.hook`.
"""

from synsimplex.integrations.gym_shield.config import ARCHITECTURES, ShieldConfig, ShieldError
from synsimplex.integrations.gym_shield.frames import he_to_world, world_to_ego
from synsimplex.integrations.gym_shield.shield import SynergisticSimplexShield

__all__ = [
    "ARCHITECTURES",
    "ShieldConfig",
    "ShieldError",
    "SynergisticSimplexShield",
    "he_to_world",
    "world_to_ego",
]
