"""Old import path of :mod:`synsimplex.lidar.io.pcd` (the io family moved into the package
``lidar/io/``): this module *is* that module, so every name, private ones included, and every
monkeypatch stay one object."""

import sys

from synsimplex.lidar.io import pcd as _moved

sys.modules[__name__] = _moved
