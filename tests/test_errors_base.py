"""Every error class synsimplex raises on bad input derives from the one base, synsimplex.Error
(issue 14), and keeps the builtin base it had (ValueError / RuntimeError) for existing callers."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import synsimplex
from synsimplex import Error


def _error_classes():
    for info in pkgutil.walk_packages(synsimplex.__path__, "synsimplex."):
        if info.name.endswith("__main__") or ".integrations.carla" in info.name:
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and obj.__module__ == module.__name__ and name.endswith("Error") \
                    and issubclass(obj, Exception):
                yield obj


def test_every_error_class_derives_from_synsimplex_error():
    classes = list(_error_classes())
    assert len(classes) >= 20  # the ~25 module errors
    stray = [f"{c.__module__}.{c.__name__}" for c in classes if not issubclass(c, Error)]
    assert not stray, stray


def test_existing_builtin_bases_are_kept():
    from synsimplex.experiments.campaign import CampaignError
    from synsimplex.lidar.io import PointCloudError
    from synsimplex.safety.layer import SafetyConfigError

    assert issubclass(PointCloudError, ValueError) and issubclass(SafetyConfigError, ValueError)
    assert issubclass(CampaignError, RuntimeError)
