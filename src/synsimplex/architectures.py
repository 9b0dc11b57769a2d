"""The closed-loop architectures, defined once (paper §Evaluation; docs/design.md "Architectures").

``ml`` — the ML layer drives alone; ``ps`` — Perception Simplex (the verified safety layer
overrides, no link); ``ss-m2s`` — Synergistic Simplex with the ML-to-safety link (admissible ML
lanes: zone policy); ``ss-s2m`` — with the safety-to-ML link (Algorithm 1: verified constraints
back to the planner); ``ss`` — both links. Table I order.

Every module that names architectures imports them from here: the safety layer's flags
(``SafetyConfig.for_architecture``), the scenario and metrics code, the report labels, the gym
shield and the CARLA agent. (The fault-graph analysis in ``core/`` has its own three-valued
``ml``/``ps``/``ss`` — a graph has no S2M link — and does not import this AV registry.)
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal, Mapping

ArchitectureName = Literal["ml", "ps", "ss-m2s", "ss-s2m", "ss"]


@dataclass(frozen=True)
class ArchitectureSpec:
    """One closed-loop architecture.

    Attributes:
        name: the key used in configs, records and summary.json.
        label: the display label of tables and plots (paper Table I).
        monitored: a safety layer sits between the ML layer and the vehicle.
        use_lanes: M2S — the safety layer reads the ML lanes (zone policy).
        use_s2m: S2M — rejected plans are recomputed under the safety layer's guardrails.
    """

    name: str
    label: str
    monitored: bool
    use_lanes: bool
    use_s2m: bool


_SPECS = (
    ArchitectureSpec("ml", "ML", monitored=False, use_lanes=False, use_s2m=False),
    ArchitectureSpec("ps", "PS", monitored=True, use_lanes=False, use_s2m=False),
    ArchitectureSpec("ss-m2s", "SS(M2S)", monitored=True, use_lanes=True, use_s2m=False),
    ArchitectureSpec("ss-s2m", "SS(S2M)", monitored=True, use_lanes=False, use_s2m=True),
    ArchitectureSpec("ss", "SS(M2S+S2M)", monitored=True, use_lanes=True, use_s2m=True),
)

#: name -> spec, in Table I order (read-only).
REGISTRY: Mapping[str, ArchitectureSpec] = MappingProxyType({a.name: a for a in _SPECS})
#: every architecture name, Table I order: ml, ps, ss-m2s, ss-s2m, ss.
ARCHITECTURES: tuple[str, ...] = tuple(REGISTRY)
#: the architectures with a safety layer (what the shield and the CARLA agent accept).
SAFETY_ARCHITECTURES: tuple[str, ...] = tuple(a.name for a in _SPECS if a.monitored)
#: (use_lanes, use_s2m) per monitored architecture: the safety layer's flags.
FLAGS: Mapping[str, tuple[bool, bool]] = MappingProxyType(
    {a.name: (a.use_lanes, a.use_s2m) for a in _SPECS if a.monitored}
)
#: display label per architecture.
LABELS: Mapping[str, str] = MappingProxyType({a.name: a.label for a in _SPECS})


def architecture(name: str) -> ArchitectureSpec:
    """The spec of ``name``; ``KeyError`` naming the known ones otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown architecture {name!r}; expected one of {', '.join(ARCHITECTURES)}") from None


def from_flags(use_lanes: bool, use_s2m: bool) -> str:
    """The monitored architecture with these safety-layer flags."""
    for name, flags in FLAGS.items():
        if flags == (bool(use_lanes), bool(use_s2m)):
            return name
    raise KeyError(f"no architecture has use_lanes={use_lanes!r}, use_s2m={use_s2m!r}")  # unreachable: 4 flag pairs


__all__ = [
    "ARCHITECTURES",
    "ArchitectureName",
    "ArchitectureSpec",
    "FLAGS",
    "LABELS",
    "REGISTRY",
    "SAFETY_ARCHITECTURES",
    "architecture",
    "from_flags",
]
