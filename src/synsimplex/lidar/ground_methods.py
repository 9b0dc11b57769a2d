"""The ground-removal methods: one registry, read by the detector, the detectability analysis and
the command line (issue 14; docs/design.md "LiDAR safety perception"; the rules themselves are in
``ground.py``'s module docstring, their analysis in docs/detectability.md).

Each method is a :class:`GroundRemover` — in the manner of depth_clustering's abstract stages: a
name, the properties the rest of the package asks of a ground remover (does it decide a column by
the column scan, does it use the sensor's noise bounds, how much of an obstacle face may it eat),
and nothing more: the ground mask a remover gives is :func:`synsimplex.lidar.ground.remover_mask`,
beside the kernels. This module imports no numpy or numba (and nothing of ``ground.py``, which
reads its properties from here), so the command line can list the methods without loading the
kernels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from synsimplex.errors import Error

#: a ground-method name (the keys of :data:`GROUND_METHODS`)
GroundMethod = Literal["noise_aware", "verified", "smoothed"]


class UnknownGroundMethod(Error, ValueError):
    """A ground-method name that is not in :data:`GROUND_METHODS`; the message lists them."""


@dataclass(frozen=True)
class GroundRemover:
    """One ground-removal method.

    Attributes:
        name: the registry key (``DetectorConfig.ground_method``, ``--ground-method``).
        summary: one line for ``--help`` and the docs.
        column_scan: ground is decided per column by scanning up from its lowest return (the
            ``verified`` family): a frame's changed columns can be re-decided alone
            (``FrameDelta``), and the analysis models the scan.
        noise_bounds: the flat test allows the sensor's stated range / angle error bounds
            (``ground.RANGE_NOISE_BOUND_M``, ``ANGLE_NOISE_BOUND_RAD``); the analysis carries them.
        face_rows_lost: beam rows of an obstacle face, beyond the one return touching the ground,
            that the method may label ground (raises h_req by as many beams).
        coverage_ground_return: the guarantee starts at this ground return of the lowest beams
            (1 = the first; 2 = the second, when one return below a face can seed a flood).
        centred_faces_only: the analysis claims faces centred on the line of sight only.
        noise_model: the return model its guarantee holds under, for the printed model line
            (None: the sensor's stated bounds, spelled out by ``noise_road_model``).
    """

    name: str
    summary: str
    column_scan: bool
    noise_bounds: bool
    face_rows_lost: int
    coverage_ground_return: int
    centred_faces_only: bool
    noise_model: str | None


#: the registry, default first (``DetectorConfig.ground_method``'s default)
GROUND_METHODS: dict[str, GroundRemover] = {
    m.name: m
    for m in (
        GroundRemover(
            name="noise_aware",
            summary="the column scan with the sensor's stated range/angle noise bounds and the road model's rise "
                    "bound (the default; the guarantee is proven and ray-cast checked for those bounds)",
            column_scan=True, noise_bounds=True, face_rows_lost=0, coverage_ground_return=1,
            centred_faces_only=False, noise_model=None,
        ),
        GroundRemover(
            name="verified",
            summary="the noise-free column scan: stops at the first obstacle pixel (the rule VOD's detectability "
                    "analysis models)",
            column_scan=True, noise_bounds=False, face_rows_lost=0, coverage_ground_return=1,
            centred_faces_only=False, noise_model="noise-free returns",
        ),
        GroundRemover(
            name="smoothed",
            summary="PRBonn depth_clustering's Savitzky-Golay + BFS (cleaner on rough ground; empirical envelope)",
            column_scan=False, noise_bounds=False, face_rows_lost=1, coverage_ground_return=2,
            centred_faces_only=True,
            noise_model="noise-free returns; empirical envelope (centred faces, from the 2nd ground return)",
        ),
    )
}
#: the method names, default first
METHODS: tuple[str, ...] = tuple(GROUND_METHODS)
DEFAULT_METHOD = METHODS[0]


def ground_method(name: object) -> GroundRemover:
    """The registered method ``name``; :class:`UnknownGroundMethod` listing the methods otherwise."""
    remover = GROUND_METHODS.get(name) if isinstance(name, str) else None
    if remover is None:
        raise UnknownGroundMethod(f"ground method must be one of {METHODS}, got {name!r}")
    return remover


def methods_help() -> str:
    """The ``--ground-method`` help: each method's summary, the default first."""
    return "; ".join(f"{m.name} = {m.summary}" for m in GROUND_METHODS.values())


__all__ = ["DEFAULT_METHOD", "GROUND_METHODS", "GroundMethod", "GroundRemover", "METHODS", "UnknownGroundMethod", "ground_method",
           "methods_help"]
