"""Old import path of :mod:`synsimplex.lidar.detectability.args` (the detectability family moved
into the ``lidar/detectability/`` package, issue 18): this name is the same module object, so
``from synsimplex.lidar.detectability_args import …`` and attribute patches keep working."""

import sys

from synsimplex.lidar.detectability import args as _module

sys.modules[__name__] = _module
