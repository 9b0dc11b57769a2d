"""Zone policies of the AV safety layer (paper §Application to AVs, "ML Layer to Safety Layer
Communication", Fig. "zoning policy"; docs/design.md "Safety layer — Zones").

* :class:`PerceptionSimplexZones` — Perception Simplex: the whole field of view is zone 1.
* :class:`LaneZones` — Synergistic Simplex with the M2S link: the ML layer's lane boundaries
  (``Proposal.lanes``, ego frame) classify each obstacle footprint:
  zone 1 = intersects the ego lane, zone 2 = intersects an adjacent lane, zone 3 = elsewhere.

Responses (:data:`ZONE_RESPONSE`): zone 1 → ``"brake"`` (emergency brake), zone 2 →
``"throttle_release"`` (throttle forced to 0, the safety layer adds no brake, steering kept),
zone 3 → ``"none"``.

Safe default: when the lanes are missing or invalid (fewer than two usable boundaries, non-finite
points, a self-intersecting or reversed lane polygon, an ego lane that does not contain the ego),
:class:`LaneZones` falls back to Perception Simplex behaviour — every obstacle is zone 1. An
obstacle reaching beyond the longitudinal extent of the lane estimate cannot be placed in a lane
and is zone 1 as well. Lane input is admissible because lane detection is independent of
obstacle detection (Theorem 2); with faulty lanes the system is outside the guarantee region of
both PS and SS (paper §Application, "Lane-Detection Correctness").
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from typing import Any, Literal, Protocol, Sequence, runtime_checkable

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from synsimplex.errors import Error
from synsimplex.safety import zone_kernels
from synsimplex.safety.interface import LaneEstimate, held_point_arrays
from synsimplex.validation import is_finite_real

Level = Literal["none", "throttle_release", "brake"]
LEVELS: tuple[Level, ...] = ("none", "throttle_release", "brake")
LEVEL_RANK: dict[str, int] = {lvl: i for i, lvl in enumerate(LEVELS)}
ZONE_RESPONSE: dict[int, Level] = {1: "brake", 2: "throttle_release", 3: "none"}


def strongest(levels: Sequence[str]) -> Level:
    """The strongest response among ``levels`` (brake > throttle_release > none)."""
    best: Level = "none"
    for lvl in levels:
        if lvl not in LEVEL_RANK:
            raise ValueError(f"unknown response level {lvl!r}; expected one of {LEVELS}")
        if LEVEL_RANK[lvl] > LEVEL_RANK[best]:
            best = lvl  # type: ignore[assignment]
    return best


@dataclass(frozen=True)
class ZoneAssignment:
    """Zones of a list of obstacle footprints.

    Attributes:
        zones: zone (1, 2 or 3) of each footprint, in input order.
        lanes_used: True when the ML lanes decided (M2S); False for PS behaviour (by policy or
            because the lanes were missing/invalid).
        reason: why — in particular the reason the lanes were rejected.
    """

    zones: tuple[int, ...]
    lanes_used: bool
    reason: str

    @property
    def responses(self) -> tuple[Level, ...]:
        return tuple(ZONE_RESPONSE[z] for z in self.zones)


@runtime_checkable
class ZonePolicy(Protocol):
    """Classifies verified obstacle footprints (ego frame) into zones 1/2/3.

    ``lanes`` is the *only* ML output a zone policy receives: the admissible M2S input.
    """

    name: str

    def classify(self, footprints: Sequence[Any], lanes: LaneEstimate | None) -> ZoneAssignment: ...


@dataclass(frozen=True)
class PerceptionSimplexZones:
    """Perception Simplex: the whole field of view is zone 1 (lanes are not used)."""

    name: str = "ps"

    def classify(self, footprints: Sequence[Any], lanes: LaneEstimate | None = None) -> ZoneAssignment:
        return ZoneAssignment(tuple(1 for _ in footprints), False, "PS: whole field of view is zone 1")


class LaneError(Error, ValueError):
    """The ML lane estimate cannot be used (the message says why)."""


@dataclass(frozen=True)
class LanePolygons:
    """Lane polygons (ego frame, m) built from a :class:`LaneEstimate`."""

    lanes: tuple[Polygon, ...]
    ego_lane: int
    x_min_m: float
    """Where the ego and adjacent lanes all have started (largest start x), m."""
    x_max_m: float
    """Where the first of the ego and adjacent lanes ends (smallest end x), m."""

    @property
    def ego(self) -> Polygon:
        return self.lanes[self.ego_lane]

    @property
    def adjacent(self) -> tuple[Polygon, ...]:
        return tuple(self.lanes[i] for i in (self.ego_lane - 1, self.ego_lane + 1) if 0 <= i < len(self.lanes))

    @functools.cached_property
    def ego_and_adjacent(self) -> np.ndarray:
        """The ego lane then the adjacent lanes, as an object array (built once per estimate)."""
        out = np.empty(1 + len(self.adjacent), dtype=object)
        out[:] = (self.ego, *self.adjacent)
        return out


def lane_polygons(lanes: LaneEstimate, *, origin_tolerance_m: float = 1.0) -> LanePolygons:
    """Build lane i's polygon from boundaries i (left) and i+1 (right); raise :class:`LaneError`
    when the estimate is unusable (see module docstring).

    Cached on the estimate's value (a lane-keeping ego sees the same boundaries tick after
    tick); an estimate with unhashable contents is simply built every time."""
    if not isinstance(lanes, LaneEstimate):
        raise LaneError(f"lanes must be a LaneEstimate, got {type(lanes).__name__}")
    tol = float(origin_tolerance_m)
    last = _LAST_LANES[0]
    if last is not None and last[0] is lanes and last[1] == tol:
        return last[2]  # the same (hashable, so immutable) estimate as last tick: no rehash
    try:
        out = _lane_polygons_cached(lanes, tol)
    except TypeError:  # unhashable boundaries (lists, arrays)
        return _build_lane_polygons(lanes, origin_tolerance_m)
    _LAST_LANES[0] = (lanes, tol, out)  # (the estimate is held so that its identity stays unique)
    return out


#: the last hashable estimate of :func:`lane_polygons`, its tolerance and its polygons (an
#: identity check is cheaper than hashing the boundaries again; errors are never stored)
_LAST_LANES: list[tuple[LaneEstimate, float, LanePolygons] | None] = [None]


@functools.lru_cache(maxsize=64)
def _lane_polygons_cached(lanes: LaneEstimate, origin_tolerance_m: float) -> LanePolygons:
    return _build_lane_polygons(lanes, origin_tolerance_m)


#: a lane polygon must have more area than this, m² (else it is empty: LaneError)
_MIN_LANE_AREA_M2 = 1e-6

_SENSOR = Point(0.0, 0.0)  # the ego-frame origin (geometries are immutable)


def _build_lane_polygons(lanes: LaneEstimate, origin_tolerance_m: float) -> LanePolygons:
    arrays = _usable_boundaries(lanes)
    if arrays is not None:  # (issue 19: one shapely call for every lane instead of one per lane)
        geoms = _lane_geoms_of(arrays)
    else:
        geoms = _checked_lane_geoms(lanes)
    return _lane_polygons_of(lanes, geoms, origin_tolerance_m)


def _usable_boundaries(lanes: LaneEstimate) -> list[np.ndarray] | None:
    """The boundaries as float64 (N, 2) arrays when there are at least two and every one is a
    finite polyline of N ≥ 2 points (the same arrays as :func:`_checked_lane_geoms` converts);
    None otherwise, where that function's checks name the first bad boundary."""
    try:
        arrays = [np.asarray(b, dtype=np.float64) for b in lanes.boundaries]
    except (TypeError, ValueError):
        return None
    if len(arrays) < 2 or any(a.ndim != 2 or a.shape[0] < 2 or a.shape[1] != 2 for a in arrays):
        return None
    if not np.isfinite(np.concatenate(arrays)).all():
        return None
    return arrays


def _lane_geoms_of(arrays: list[np.ndarray]) -> np.ndarray:
    """Lane i's polygon for every i, from boundary i then boundary i + 1 reversed (the rings
    :func:`_checked_lane_geoms` stacks), all in one ``shapely.from_ragged_array`` call: the same
    coordinates, closed alike, so the same polygons (tests/safety/test_lane_polygons_one_call.py)."""
    parts: list[np.ndarray] = []
    ring_ends = [0]
    for left, right in zip(arrays[:-1], arrays[1:]):
        parts += (left, right[::-1])
        ring_ends.append(ring_ends[-1] + len(left) + len(right))
    coords = np.concatenate(parts)
    ring_offsets = np.asarray(ring_ends, dtype=np.int64)
    return shapely.from_ragged_array(shapely.GeometryType.POLYGON, coords,
                                     (ring_offsets, np.arange(len(ring_ends), dtype=np.int64)))


def _checked_lane_geoms(lanes: LaneEstimate) -> np.ndarray:
    """The lane polygons (object array) of an estimate checked boundary by boundary (LaneError
    naming the first bad one)."""
    arrays = []
    for i, b in enumerate(lanes.boundaries):
        try:
            arr = np.asarray(b, dtype=np.float64)
        except (TypeError, ValueError):
            raise LaneError(f"lane boundary {i} is not a polyline of numbers: {b!r}") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
            raise LaneError(f"lane boundary {i} must be an (N>=2, 2) polyline, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise LaneError(f"lane boundary {i} has non-finite points")
        arrays.append(arr)
    # the lane polygons, then each test on all of them in one call (the same rings as
    # Polygon(ring) lane by lane, so the same polygons; the errors of the first failing lane)
    rings = [np.vstack([arrays[i], arrays[i + 1][::-1]]) for i in range(len(arrays) - 1)]
    geoms = np.empty(len(rings), dtype=object)
    geoms[:] = [shapely.polygons(r) for r in rings]
    return geoms


def _lane_polygons_of(lanes: LaneEstimate, geoms: np.ndarray, origin_tolerance_m: float) -> LanePolygons:
    """The :class:`LanePolygons` of the lane polygons ``geoms``, each test on all of them in one
    call (LaneError for the first failing lane)."""
    valid, area = shapely.is_valid(geoms).tolist(), shapely.area(geoms).tolist()
    ccw = shapely.is_ccw(shapely.get_exterior_ring(geoms)).tolist()
    for i in range(len(geoms)):
        if not valid[i] or area[i] <= _MIN_LANE_AREA_M2:
            raise LaneError(f"lane {i} polygon is invalid or empty (boundaries {i} and {i + 1} cross or coincide)")
        # left boundary forward, right boundary back = clockwise; counter-clockwise = swapped boundaries
        if ccw[i]:
            raise LaneError(f"lane {i}: boundary {i} is not to the left of boundary {i + 1} (order must be left to right)")
    polys = geoms.tolist()
    ego = polys[lanes.ego_lane]
    gap = ego.distance(_SENSOR)
    if gap > origin_tolerance_m:
        raise LaneError(f"ego lane {lanes.ego_lane} is {gap:.2f} m from the ego (> {origin_tolerance_m} m): inconsistent")
    near = [i for i in (lanes.ego_lane - 1, lanes.ego_lane, lanes.ego_lane + 1) if 0 <= i < len(polys)]
    # the lanes are only known up to where the shortest of the ego and adjacent lanes ends
    # (min / max of the same floats as numpy's, on the bounds rows as lists: a few lanes)
    box = shapely.bounds(geoms).tolist()
    x_max = min(box[i][2] for i in near)
    x_min = max(box[i][0] for i in near)
    return LanePolygons(tuple(polys), lanes.ego_lane, float(x_min), float(x_max))


@dataclass(frozen=True)
class LaneZones:
    """Synergistic Simplex zones from the ML lane estimate (M2S).

    Attributes:
        margin_m: footprints are buffered by this much (m) before the lane test (0 = plain
            intersection, as the paper).
        origin_tolerance_m: the ego lane polygon must lie within this distance of the ego (m).
    """

    margin_m: float = 0.0
    origin_tolerance_m: float = 1.0
    name: str = "lanes"

    def __post_init__(self) -> None:
        for field_name in ("margin_m", "origin_tolerance_m"):
            v = getattr(self, field_name)
            if not is_finite_real(v) or v < 0:
                raise ValueError(f"LaneZones.{field_name} must be finite and >= 0, got {v!r}")

    def classify(self, footprints: Sequence[Any], lanes: LaneEstimate | None,
                 coordinates: tuple[np.ndarray, np.ndarray] | None = None) -> ZoneAssignment:
        """The zones of ``footprints``; ``coordinates``: their ``shapely.get_coordinates(...,
        return_index=True)`` when the caller has them (plain polygons without holes, as the
        assess stage's tracking reads them), else read here."""
        n = len(footprints)
        if lanes is None:
            return ZoneAssignment((1,) * n, False, "no ML lanes: PS fallback (zone 1 everywhere)")
        certain = _certain_zones(footprints, lanes, coordinates) if self.margin_m == 0 else None
        if certain is not None:  # (issue 19: GEOS's answers without GEOS; else GEOS decides below)
            return certain
        try:
            lp = lane_polygons(lanes, origin_tolerance_m=self.origin_tolerance_m)
        except LaneError as exc:
            return ZoneAssignment((1,) * n, False, f"invalid ML lanes ({exc}): PS fallback (zone 1 everywhere)")
        if n == 0:
            return ZoneAssignment((), True, "lanes valid")
        return self._classify_geos(footprints, lp)

    def _classify_geos(self, footprints: Sequence[Any], lp: LanePolygons) -> ZoneAssignment:
        """The zones of ``footprints`` from GEOS's lane tests (the reference of :meth:`classify`)."""
        geoms = np.asarray([shapely.buffer(f, self.margin_m) if self.margin_m > 0 else f for f in footprints], dtype=object)
        # one elementwise call: column 0 = the ego lane, then the adjacent lanes
        inside = shapely.intersects(geoms[:, None], lp.ego_and_adjacent[None, :])
        x_max = np.ascontiguousarray(shapely.bounds(geoms)[:, 2])  # (bounds: xmin, ymin, xmax, ymax)
        zones, beyond_only = zone_kernels.lane_zones(inside, x_max, lp.x_max_m)
        return ZoneAssignment(tuple(zones.tolist()), True, _zones_reason(bool(beyond_only), lp.x_max_m))


@dataclass(frozen=True)
class _LaneRings:
    """An estimate's boundaries as one (P, 2) array with starts (B + 1), whether the zone kernels
    certify the lanes usable (zone_kernels.lanes_certified) and where the ego and adjacent lanes
    end (:attr:`LanePolygons.x_max_m`), m; for certified lanes also the zoned lanes' rings, their
    starts and edge boxes (zone_kernels.zoned_lane_rings: built once per estimate, not per tick)."""

    coords: np.ndarray
    starts: np.ndarray
    certified: bool
    x_max_m: float
    zoned: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _lane_rings(lanes: LaneEstimate) -> _LaneRings | None:
    """The :class:`_LaneRings` of a hashable estimate of numbers (cached like :func:`lane_polygons`:
    identity, then value), or of one that holds its points (``LaneEstimate.point_arrays``: made from
    them, without converting or hashing the polylines), else None."""
    last = _LAST_RINGS[0]
    if last is not None and last[0] is lanes:
        return last[1]
    held = held_point_arrays(lanes)
    if held is not None and len(held[0]):  # (issue 19) the estimate's own arrays: nothing converted or hashed
        # (writeable copies: the kernels' argument types are those of the converted polylines)
        out = _rings_of(np.array(held[0]), np.array(held[1]), lanes.ego_lane)
        _LAST_RINGS[0] = (lanes, out)
        return out
    # (one equal to the last: the lru_cache's answer for an equal key, without hashing every
    # boundary point — the ML layer's lanes are a new object of the same value tick after tick;
    # anything but a plain LaneEstimate goes through the cache)
    if last is not None and _same_lanes(last[0], lanes):
        return last[1]
    try:
        out = _lane_rings_cached(lanes)
    except TypeError:  # unhashable boundaries: GEOS decides
        return None
    _LAST_RINGS[0] = (lanes, out)  # (the estimate is held so that its identity stays unique)
    return out


_LAST_RINGS: list[tuple[LaneEstimate, _LaneRings | None] | None] = [None]


def _same_lanes(held: LaneEstimate, lanes: Any) -> bool:
    """Is ``lanes`` a plain LaneEstimate equal to the held (hashable) one, as the cache's key
    comparison would find it? False where a comparison raises (the cache's path decides)."""
    if type(lanes) is not LaneEstimate or type(held) is not LaneEstimate:
        return False
    try:
        return bool(held.ego_lane == lanes.ego_lane and held.boundaries == lanes.boundaries)
    except Exception:
        return False


@functools.lru_cache(maxsize=64)
def _lane_rings_cached(lanes: LaneEstimate) -> _LaneRings | None:
    try:  # (all points in one array, ragged boundaries too; anything but (x, y) numbers: GEOS's path)
        coords = np.asarray([p for b in lanes.boundaries for p in b], dtype=np.float64)
        lengths = [len(b) for b in lanes.boundaries]
    except (TypeError, ValueError):
        return None
    if coords.ndim != 2 or coords.shape[1] != 2:
        return None
    return _rings_of(coords, np.asarray([0, *itertools.accumulate(lengths)], dtype=np.int64), lanes.ego_lane)


def _rings_of(coords: np.ndarray, starts: np.ndarray, ego_lane: int) -> _LaneRings:
    """The :class:`_LaneRings` of boundaries ``coords[starts[i]:starts[i + 1]]`` ((P, 2) float64, m)."""
    ok, x_max = zone_kernels.lanes_certified(coords, starts, int(ego_lane), _MIN_LANE_AREA_M2)
    zoned = zone_kernels.zoned_lane_rings(coords, starts, int(ego_lane)) if ok else None
    return _LaneRings(coords, starts, bool(ok), float(x_max), zoned)


def _certain_zones(footprints: Sequence[Any], lanes: LaneEstimate,
                   coordinates: tuple[np.ndarray, np.ndarray] | None = None) -> ZoneAssignment | None:
    """:meth:`LaneZones.classify` (margin 0) where the zone kernels are certain of every lane
    test — the same zones and reason as GEOS's path; None elsewhere. ``coordinates``: the
    footprints' (coords, index), polygons without holes (tests/safety/test_tracking_kernels.py)."""
    if not isinstance(lanes, LaneEstimate):
        return None
    rings = _lane_rings(lanes)
    if rings is None or not rings.certified:
        return None
    if len(footprints) == 0:
        return ZoneAssignment((), True, "lanes valid")
    if not all(type(f) is Polygon for f in footprints):  # (anything else: GEOS's path, its errors)
        return None
    if coordinates is None:
        geoms = np.asarray(footprints, dtype=object)
        coords, index = shapely.get_coordinates(geoms, return_index=True)
        holes = shapely.get_num_interior_rings(geoms)
    else:
        (coords, index), holes = coordinates, np.zeros(len(footprints), dtype=np.int64)
    # (zone_kernels.certain_lane_zones' answer, on the lanes' rings prepared once per estimate)
    zones, status = zone_kernels.ring_lane_zones(coords, index, holes, *rings.zoned, rings.x_max_m)
    if status < 0:  # some lane test is uncertain
        return None
    return ZoneAssignment(tuple(zones.tolist()), True, _zones_reason(status == 1, rings.x_max_m))


def _zones_reason(beyond_only: bool, lanes_end_m: float) -> str:
    reason = "zones from ML lanes"
    if beyond_only:
        reason += f"; obstacle beyond the lane estimate (x > {lanes_end_m:.1f} m) is zone 1"
    return reason
