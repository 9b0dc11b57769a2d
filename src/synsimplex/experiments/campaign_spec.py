"""Campaign spec (YAML): N randomized scenarios × architectures, plain ranges and choices plus
draws relative to each draw's envelope (experiments/boundary.py); docs/experiments.md "Spec schema"."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from synsimplex.experiments.boundary import Boundary
from synsimplex.experiments.campaign_exec import EXECUTORS
from synsimplex.experiments.campaign_store import CampaignError
from synsimplex.experiments.campaign_tasks import EpisodeTask, resolved_fingerprint


#: Spec range name → (scenario ``--set`` key, lower bound, strict?): every value drawn must be
#: >= (or > when strict) the bound. The obstacle keys address the scenario's first obstacle.
RANGE_FIELDS: dict[str, tuple[str, float | None, bool]] = {
    "obstacle_distance_m": ("obstacles.0.distance_m", 0.0, True),
    "obstacle_height_m": ("obstacles.0.height_m", 0.0, True),
    "obstacle_width_m": ("obstacles.0.width_m", 0.0, True),
    "lateral_offset_m": ("obstacles.0.lateral_offset_m", None, False),
    "inner_edge_offset_m": ("obstacles.0.inner_edge_offset_m", None, False),
    "ego_speed_mps": ("ego.cruise_speed_mps", 0.0, True),
    "lidar_rate_hz": ("lidar.rate_hz", 0.0, True),
    # added for falsification by search (issue 20): the decoy ML detection's gap behind the missed obstacle
    "decoy_gap_m": ("fault.decoy_gap_m", 0.0, True),
}


#: Spec choice name → scenario ``--set`` key.
CHOICE_FIELDS: dict[str, str] = {
    "sensor": "lidar.sensor",
    "fault": "fault.type",
    "obstacle_kind": "obstacles.0.kind",
    "preset": "preset",
    "lidar_rate_hz": "lidar.rate_hz",
}


def _known_faults() -> tuple[str, ...]:
    from synsimplex.sim import scenarios

    return tuple(scenarios.FAULT_TYPES)


class Ranges(BaseModel):
    """Uniform ranges ``[min, max]`` of the randomized scenario parameters (omit = scenario default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    obstacle_distance_m: tuple[float, float] | None = None
    obstacle_height_m: tuple[float, float] | None = None
    obstacle_width_m: tuple[float, float] | None = None
    lateral_offset_m: tuple[float, float] | None = None
    inner_edge_offset_m: tuple[float, float] | None = None
    ego_speed_mps: tuple[float, float] | None = None
    lidar_rate_hz: tuple[float, float] | None = None
    #: the decoy detection's gap behind the missed obstacle, m (fault.decoy_gap_m; issue 20)
    decoy_gap_m: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _check(self) -> "Ranges":
        for name, (_, bound, strict) in RANGE_FIELDS.items():
            value = getattr(self, name)
            if value is None:
                continue
            lo, hi = value
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"{name} must be finite, got [{lo}, {hi}]")
            if lo > hi:
                raise ValueError(f"{name}: min {lo} > max {hi}")
            if bound is not None and (lo <= bound if strict else lo < bound):
                raise ValueError(f"{name} must be {'>' if strict else '>='} {bound:g}, got min {lo}")
        return self


class Choices(BaseModel):
    """Discrete parameters drawn uniformly per scenario (omit = scenario default)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sensor: list[str] | None = Field(default=None, min_length=1)
    fault: list[str] | None = Field(default=None, min_length=1)
    obstacle_kind: list[str] | None = Field(default=None, min_length=1)
    preset: list[str] | None = Field(default=None, min_length=1)
    #: discrete LiDAR frame rates, Hz: each distinct rate costs one v_max_safe computation
    #: (~0.1-0.2 s) per process, so a few values are much cheaper than a continuous range.
    lidar_rate_hz: list[float] | None = Field(default=None, min_length=1)

    @field_validator("lidar_rate_hz")
    @classmethod
    def _rates(cls, value):
        if value is None:
            return value
        for r in value:
            if not (math.isfinite(r) and 0 < r <= 100):
                raise ValueError(f"LiDAR rate must be in (0, 100] Hz, got {r!r}")
        return value

    @field_validator("obstacle_kind")
    @classmethod
    def _kinds(cls, value):
        from synsimplex.sim.world import OBSTACLE_KINDS

        return _one_of(value, sorted(OBSTACLE_KINDS), "obstacle kind")

    @field_validator("preset")
    @classmethod
    def _presets(cls, value):
        from synsimplex.sim.scenarios import PRESET_RATES_HZ

        return _one_of(value, list(PRESET_RATES_HZ), "scenario preset")

    @field_validator("sensor")
    @classmethod
    def _sensors(cls, value):
        from synsimplex.lidar.sensors import preset_names

        return _one_of(value, preset_names(), "sensor preset")

    @field_validator("fault")
    @classmethod
    def _faults(cls, value):
        return _one_of(value, list(_known_faults()), "fault type")


def _one_of(value: list[str] | None, known: Sequence[str], what: str) -> list[str] | None:
    """Every listed choice must be a known name (pydantic validator body; None = not drawn)."""
    if value is None:
        return value
    for item in value:
        if item not in known:
            raise ValueError(f"unknown {what} {item!r} (choose from {', '.join(known)})")
    return value


#: most draws a campaign may have: tasks are built (and every draw validated) before the first
#: episode runs, so the bound is checked before anything is allocated (10x the 10,000-draw run)
MAX_EPISODES = 100_000


#: spec fields that do not change any episode: a folder may be resumed with other values
_DIGEST_EXCLUDED = frozenset({"episodes", "jobs", "executor", "address"})


class CampaignSpec(BaseModel):
    """A randomized falsification campaign (examples/campaigns/*.yaml; docs/experiments.md).

    Draw ``i`` (0 ≤ i < episodes) samples every range and choice with its own generator
    ``numpy.random.default_rng([seed, i])`` and runs on *every* listed architecture with the
    episode seed ``seed + i``; the drawn values become ``--set`` overrides of ``scenario``, so each
    episode is reproducible with one ``synsimplex run`` command.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(default="campaign", min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    scenario: str = Field(min_length=1)
    episodes: int = Field(gt=0, le=MAX_EPISODES)
    seed: int = Field(default=0, ge=0)
    architectures: list[str] = Field(min_length=1)
    ranges: Ranges = Ranges()
    choices: Choices = Choices()
    set: dict[str, str | float | int | bool] = Field(default_factory=dict)
    executor: str = "process"
    jobs: int | None = Field(default=None, gt=0)
    address: str | None = None
    trace: bool = False
    decimals: int = Field(default=3, ge=0, le=9)
    #: draws relative to each draw's own envelope (experiments/boundary.py)
    boundary: Boundary = Boundary()
    #: a mutant of experiments/boundary.py MUTANTS (``--mutate``): same draws, one safeguard removed
    mutation: str | None = None

    @field_validator("mutation")
    @classmethod
    def _mutation(cls, value):
        from synsimplex.experiments.boundary import MUTANTS

        if value is not None and value not in MUTANTS:
            raise ValueError(f"unknown mutant {value!r} (choose from {', '.join(MUTANTS)})")
        return value

    @field_validator("architectures")
    @classmethod
    def _archs(cls, value):
        from synsimplex.sim.metrics import ARCHITECTURE_ORDER

        for a in value:
            if a not in ARCHITECTURE_ORDER:
                raise ValueError(f"unknown architecture {a!r} (choose from {', '.join(ARCHITECTURE_ORDER)})")
        if len(set(value)) != len(value):
            raise ValueError(f"architectures listed twice: {value}")
        return value

    @field_validator("executor")
    @classmethod
    def _executor(cls, value):
        if value not in EXECUTORS:
            raise ValueError(f"unknown executor {value!r} (choose from {', '.join(EXECUTORS)})")
        return value

    @model_validator(mode="after")
    def _address(self) -> "CampaignSpec":
        both = [n for n in CHOICE_FIELDS if n in RANGE_FIELDS and getattr(self.choices, n) is not None
                and getattr(self.ranges, n) is not None]
        if both:
            raise ValueError(f"{both[0]} is given both as a range and as choices; keep one")
        if self.address is not None and self.executor != "ray":
            raise ValueError(f"address {self.address!r} needs executor 'ray' (got {self.executor!r})")
        return self

    def digest(self) -> str:
        """SHA-256 of the spec without the fields that do not change episodes (episode count,
        jobs, executor, address): a folder's records belong to one digest (:class:`CampaignFolder`)."""
        payload = json.dumps(self.model_dump(mode="json", exclude=set(_DIGEST_EXCLUDED)), sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()

    def draw(self, i: int) -> list[tuple[str, str]]:
        """The ``--set`` overrides of draw ``i``: fixed ``set`` entries first, then the ranges and
        choices in a fixed order, values rounded to ``decimals``, then the ``boundary`` values
        (relative to the draw's envelope) and the mutant's overrides."""
        return self.draw_with_context(i)[0]

    def draw_with_context(self, i: int, rng: Any = None) -> tuple[list[tuple[str, str]], Any]:
        """:meth:`draw` and the draw's envelope (:class:`~synsimplex.experiments.boundary.DrawContext`,
        None without a ``boundary`` section), computed from the unmutated draw. ``rng``: the
        generator the values are drawn from (default ``default_rng([seed, i])``; a search passes
        one that places every value, experiments/search.py)."""
        from synsimplex.experiments.boundary import (MUTANTS, boundary_pairs, draw_context, draw_obstacle_class,
                                                     noise_adjust_pairs)
        from synsimplex.sim.scenarios import _safety_config_fields

        pairs, rng = self._plain_draw(i, rng)
        if not self.boundary.active and self.mutation is None:
            return pairs, None
        cls = draw_obstacle_class(self.boundary, rng)  # first: a class stating the layer's model moves the envelope
        if cls is not None and cls.layer_model:
            pairs = _replacing(pairs, cls.layer_pairs())
        ctx = draw_context(self.scenario, pairs)
        noise_margin = noise_adjust_pairs(self.boundary, ctx, self.decimals)
        if noise_margin:  # the envelope with adjust absorbing the bounded noise (its v_max_safe)
            pairs = _replacing(pairs, noise_margin)
            ctx = draw_context(self.scenario, pairs)
        mutant = MUTANTS[self.mutation] if self.mutation is not None else None
        mutated = list(mutant.safety(ctx, _safety_config_fields()).items()) if mutant is not None else []
        basis = draw_context(self.scenario, pairs + mutated).v_max_safe_mps if mutant and mutant.speed_from_layer else None
        drawn = boundary_pairs(self.boundary, ctx, rng, mutant, self.decimals, basis, cls=cls)
        if cls is not None and cls.layer_model:  # h_min moved to its cell edge: one key, one value
            moved = {k for k, _ in drawn} & {k for k, _ in cls.layer_pairs()}
            pairs = [(k, v) for k, v in pairs if k not in moved]
        pairs = pairs + drawn + mutated
        return pairs, ctx

    def _plain_draw(self, i: int, rng: Any = None) -> tuple[list[tuple[str, str]], Any]:
        import numpy as np

        rng = np.random.default_rng([self.seed, i]) if rng is None else rng
        pairs = [(k, _as_text(v)) for k, v in self.set.items()]
        for name, (key, _, _) in RANGE_FIELDS.items():
            value = getattr(self.ranges, name)
            if value is not None:
                x = round(float(rng.uniform(value[0], value[1])), self.decimals)
                pairs.append((key, _as_text(min(max(x, value[0]), value[1]))))
        for name, key in CHOICE_FIELDS.items():
            options = getattr(self.choices, name)
            if options is not None:
                pairs.append((key, _as_text(options[int(rng.integers(len(options)))])))
        return pairs, rng

    def tasks(self, episodes: int | None = None, *, resolve: bool = True) -> list[EpisodeTask]:
        """All tasks of the campaign (``episodes`` overrides the spec's count). With ``resolve``
        every draw is loaded through ``load_scenario`` (a bad key or value fails here, before
        anything runs) and its resolved configuration enters the task key."""
        n = self.episodes if episodes is None else episodes
        return [task for i in range(n) for task in self.draw_tasks(i, resolve=resolve)]

    def draw_tasks(self, i: int, *, resolve: bool = True, rng: Any = None,
                   params: tuple[tuple[str, Any], ...] = ()) -> list[EpisodeTask]:
        """The tasks of draw ``i`` (one per architecture; see :meth:`tasks`), its values drawn from
        ``rng`` (:meth:`draw_with_context`); ``params`` are added to every task's params."""
        try:
            pairs, ctx = self.draw_with_context(i, rng)
            overrides = tuple(pairs)
            digest = resolved_fingerprint(self.scenario, overrides) if resolve else ""
        except (ValueError, KeyError, OSError) as exc:
            shown = ", ".join(f"{k}={v}" for k, v in self._plain_draw(i)[0]) if rng is None else "searched values"
            raise CampaignError(f"scenario {self.scenario!r} with draw {i} ({shown}): {exc}") from None
        params = (("draw", i),) + tuple(params)
        if ctx is not None:  # the draw's true envelope, whatever the mutant makes the layer assume
            h_env = next((float(v) for k, v in pairs if k == "safety.h_min_m"), ctx.h_min_m) \
                if self.boundary.h_min_at_cell_edge else ctx.h_min_m
            params += (("param_v_max_safe_envelope_mps", ctx.v_max_safe_mps), ("mutation", self.mutation),
                       ("param_h_min_envelope_m", h_env))
        return [EpisodeTask(self.name, self.scenario, arch, self.seed + i, overrides, digest, params=params)
                for arch in self.architectures]


def _replacing(pairs: list[tuple[str, str]], new: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``pairs`` with ``new`` appended and every earlier value of its keys dropped (one key, one
    value: a boundary value replaces a fixed ``set`` one)."""
    keys = {k for k, _ in new}
    return [(k, v) for k, v in pairs if k not in keys] + list(new)


def _as_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def load_campaign_spec(path: Path | str, **overrides: Any) -> CampaignSpec:
    """Read and validate a campaign spec YAML; ``overrides`` (non-None) replace top-level fields
    (the CLI's --jobs, --executor, --address). Raises CampaignError naming the field."""
    from synsimplex.safe_load import load_file

    path = Path(path)
    # the hardened reader: size, UTF-8, no aliases, depth, duplicate keys, integers; one line naming the file
    data = load_file(path, "campaign spec", error=CampaignError)
    if not isinstance(data, dict):
        raise CampaignError(f"campaign spec {str(path)!r} must be a mapping, got {type(data).__name__}")
    data.update({k: v for k, v in overrides.items() if v is not None})
    return spec_from_dict(data, source=str(path))


def spec_from_dict(data: dict, source: str = "campaign spec") -> CampaignSpec:
    """Validate a spec mapping (CampaignError naming the first bad field and value)."""
    try:
        return CampaignSpec.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
            msg = err["msg"].removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                msg = "unknown field"
            got = err.get("input")
            problems.append(f"{loc}: {msg}" + (f" (got {got!r})" if err["type"] != "value_error" and not isinstance(got, dict) else ""))
        raise CampaignError(f"{source}: " + "; ".join(problems)) from None

