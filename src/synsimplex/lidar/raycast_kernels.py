"""Old import path of :mod:`synsimplex.lidar.raycast.kernels` (the raycast family moved into the
``lidar/raycast/`` package): this name is the same module object, so every name, private ones
included, and every attribute patch stay one object."""

import sys

from synsimplex.lidar.raycast import kernels as _moved

sys.modules[__name__] = _moved
