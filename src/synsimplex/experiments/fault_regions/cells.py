"""The fault-regions study's vocabulary: regions, architectures, the zones-only ablation label, the
scenario of each experiment, and cell names (``exp1-r1``, ``exp2-r2-drift``) with their order."""

from __future__ import annotations

from synsimplex.architectures import LABELS
from synsimplex.experiments.fault_regions.lane_faults import LANE_FAULT_KINDS
from synsimplex.experiments.fault_regions.stats import StudyError

REGIONS: tuple[str, ...] = ("r1", "r2", "r3")
REGION_LABELS: dict[str, str] = {
    "r1": "region 1: obstacle-detection fault only",
    "r2": "region 2: lane + obstacle-detection faults",
    "r3": "region 3: lane-detection fault only",
}
#: the architectures of the study, in table order
STUDY_ARCHITECTURES: tuple[str, ...] = ("ml", "ps", "ss-m2s", "ss")
#: the zones-only ablation's label in records and tables (runs as ``ss-m2s`` with the promotion off)
ZONES_ONLY: str = "ss-m2s-zones"
#: experiment → scenario file (examples/scenarios/<name>.yaml)
REGION_SCENARIOS: dict[str, str] = {"exp1": "region_exp1", "exp2": "region_exp2"}


def cell_name(experiment: str, region: str, kind: str | None) -> str:
    """The study key of one cell, e.g. ``exp1-r1`` or ``exp2-r2-drift`` (also the trace-file stem)."""
    return f"{experiment}-{region}" + (f"-{kind}" if kind else "")


def parse_cell(name: str) -> tuple[str, str, str | None]:
    """Inverse of :func:`cell_name`."""
    parts = str(name).split("-")
    if len(parts) not in (2, 3) or parts[1] not in REGIONS or (len(parts) == 3 and parts[2] not in LANE_FAULT_KINDS):
        raise StudyError(f"not a fault-regions cell name: {name!r} (e.g. exp1-r1, exp2-r2-shift)")
    return parts[0], parts[1], (parts[2] if len(parts) == 3 else None)


def _arch_key(arch: str) -> tuple[int, str]:
    order = ("ml", "ps", "ss-m2s", "ss-s2m", "ss", ZONES_ONLY)
    return (order.index(arch), arch) if arch in order else (len(order), arch)


def _cell_sort_key(name: str) -> tuple:
    exp, region, kind = parse_cell(name)
    return (exp, REGIONS.index(region), LANE_FAULT_KINDS.index(kind) if kind else -1)


ARCH_LABELS: dict[str, str] = {**LABELS, ZONES_ONLY: "SS(M2S) zones only"}
