"""Beyond static obstacles: obstacles moving away from the ego and obstacles crossing its lane,
in closed loop (paper §Application to AVs, Assumption "Static Obstacles"; docs/beyond-the-paper.md).

The paper inherits "all obstacles are static" from Perception Simplex and notes that the
guarantee still holds for obstacles moving *away* from the ego (motion away only adds stopping
distance: the safety layer brakes as if the obstacle were parked where it last saw it, and it is
never closer than that), but not for crossing agents. Two scenarios test both statements:

* ``examples/scenarios/moving_away.yaml`` — a vehicle in the ego lane driving away along the road,
  slower than the ego, missed by the ML layer (replay fault). **In-envelope** (the scene's
  :attr:`~synsimplex.sim.scenarios.ScenarioInstance.in_envelope`): ego speed ≤ v_max_safe, obstacle
  ≥ h_min high and ≥ 1.8 m wide, lanes correct, and every obstacle parked or moving straight away
  along the road (velocity along the road ≥ 0, no lateral component). Theory: PS and SS never
  collide there.
* ``examples/scenarios/crossing.yaml`` — a vehicle crossing the road from the right, entering the
  ego lane laterally in front of the ego, missed by the ML layer. Never in the envelope (it moves
  laterally towards the ego's path); ``static_premises`` says whether everything *else* the
  guarantee needs holds. No guarantee: the numbers are recorded, not asserted.

Each record gets kinematic diagnostics computed from the sampled scene alone (a constant-speed ego,
no safety layer): ``conflict_at_cruise`` (an ego holding its cruise speed would hit the obstacle)
and ``lane_entry_margin_m`` (distance the ego still has to the obstacle when the obstacle first
overlaps the ego lane, minus the safety layer's braking distance D_b(v) = v·τ + v²/(2a): ≥ 0 means
a layer that only brakes for in-lane obstacles could still stop after the lane entry).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from synsimplex.experiments.campaign import EpisodeTask, resolved_fingerprint, run_task
from synsimplex.experiments.fault_regions import ARCH_LABELS, STUDY_ARCHITECTURES, StudyError, _arch_key, _truthy, rate_cell

#: study key → scenario (examples/scenarios/<name>.yaml)
DYNAMIC_SCENARIOS: dict[str, str] = {"moving_away": "moving_away", "crossing": "crossing"}


# ----------------------------------------------------------------------------------------------
# kinematic diagnostics (constant-speed ego, straight road)
# ----------------------------------------------------------------------------------------------
def _interval_when(p0: float, half: float, vel: float, lo: float, hi: float) -> tuple[float, float] | None:
    """Times t >= 0 when the interval [p0 − half, p0 + half] + vel·t overlaps [lo, hi] (None: never)."""
    a, b = lo - half - p0, hi + half - p0  # need vel·t in [a, b]
    if abs(vel) < 1e-12:
        return (0.0, math.inf) if a <= 0.0 <= b else None
    t1, t2 = sorted((a / vel, b / vel))
    if t2 < 0.0:
        return None
    return max(t1, 0.0), t2


def crossing_kinematics(instance: Any, *, a_brake_mps2: float, latency_s: float) -> dict:
    """Diagnostics of the first obstacle of a sampled scene for an ego holding its cruise speed.

    Args:
        instance: a :class:`~synsimplex.sim.scenarios.ScenarioInstance`.
        a_brake_mps2: the safety layer's guaranteed deceleration a, m/s².
        latency_s: its latency τ (LiDAR period + control latency), s.

    Returns ``{"conflict_at_cruise": bool, "lane_entry_t_s": s | None, "lane_entry_margin_m": m | None}``
    (see the module docstring; a conflict counts only before the ego would complete the route); None
    when the obstacle never overlaps the ego lane ahead.
    """
    sc = instance.scenario
    ob = instance.obstacles[0]
    wc = instance.world_config
    vp = wc.vehicle
    v = float(instance.cruise_speed_mps)
    vx, vy = ob.velocity_xy()
    x_offset = sc.lidar.x_offset_m
    ego_cx = -x_offset  # ego centre at t = 0 (the LiDAR reference point is at x = 0)
    lane_y = wc.lane_center_y(sc.ego.lane)
    half_l = 0.5 * (abs(math.cos(ob.yaw_rad)) * ob.length_m + abs(math.sin(ob.yaw_rad)) * ob.width_m)
    half_w = 0.5 * (abs(math.sin(ob.yaw_rad)) * ob.length_m + abs(math.cos(ob.yaw_rad)) * ob.width_m)
    # longitudinal overlap of the bodies, in the ego's moving frame: relative velocity vx − v
    lon = _interval_when(ob.x_m - ego_cx, half_l, vx - v, -0.5 * vp.length_m, 0.5 * vp.length_m)
    body = _interval_when(ob.y_m, half_w, vy, lane_y - 0.5 * vp.width_m, lane_y + 0.5 * vp.width_m)
    t_route_end = wc.route_length_m / v if v > 0 else math.inf  # the episode ends there (route completed)
    conflict = bool(lon and body and max(lon[0], body[0]) <= min(lon[1], body[1], t_route_end))
    lane = _interval_when(ob.y_m, half_w, vy, lane_y - 0.5 * wc.lane_width_m, lane_y + 0.5 * wc.lane_width_m)
    entry_t = margin = None
    if lane is not None:
        entry_t = lane[0]
        gap = (ob.x_m + vx * entry_t - half_l) - (ego_cx + v * entry_t + 0.5 * vp.length_m)
        if gap > 0.0:
            margin = gap - (v * latency_s + v * v / (2.0 * a_brake_mps2))
        else:
            margin = None  # the ego is already level with or past the obstacle at lane entry
    return {"conflict_at_cruise": conflict, "lane_entry_t_s": entry_t,
            "lane_entry_margin_m": None if margin is None else round(margin, 3)}


def static_premises(instance: Any) -> bool:
    """Would the scene be in the envelope if its obstacles were parked? (speed ≤ v_max_safe,
    obstacle size, lanes): everything the guarantee needs except the static-obstacle assumption."""
    parked = tuple(replace(o, speed_mps=0.0) for o in instance.obstacles)
    return bool(replace(instance, obstacles=parked).in_envelope)


def crossing_class(record: Mapping[str, Any]) -> str:
    """``no-conflict`` (a constant-speed ego would miss it), ``stoppable`` (conflict; lane-entry
    margin ≥ 0) or ``late-entry`` (conflict; it enters the lane within the braking distance, or
    beside the ego)."""
    if not _truthy(record.get("conflict_at_cruise")):
        return "no-conflict"
    m = record.get("lane_entry_margin_m")
    return "stoppable" if m is not None and float(m) >= 0.0 else "late-entry"


# ----------------------------------------------------------------------------------------------
# tasks and the episode function
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DynamicStudy:
    """What ``synsimplex study dynamic`` runs: every scenario × ``runs`` seeds × architectures."""

    runs: int = 30
    seed: int = 0
    scenarios: Mapping[str, str] = None  # type: ignore[assignment]
    architectures: tuple[str, ...] = STUDY_ARCHITECTURES

    def __post_init__(self) -> None:
        from synsimplex.sim.runner import ARCHITECTURES

        if self.scenarios is None:
            object.__setattr__(self, "scenarios", dict(DYNAMIC_SCENARIOS))
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise StudyError(f"runs must be an integer >= 1, got {self.runs!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise StudyError(f"seed must be an integer >= 0, got {self.seed!r}")
        archs = tuple(self.architectures)
        bad = [a for a in archs if a not in ARCHITECTURES]
        if bad or not archs or len(set(archs)) != len(archs):
            raise StudyError(f"architectures must be distinct values of {', '.join(ARCHITECTURES)}, got {list(archs)!r}")
        if not self.scenarios:
            raise StudyError("scenarios must not be empty")

    def tasks(self) -> list[EpisodeTask]:
        out = []
        for study, scenario in self.scenarios.items():
            try:
                digest = resolved_fingerprint(scenario)
            except (ValueError, OSError) as exc:
                raise StudyError(f"scenario {scenario!r} of {study}: {exc}") from None
            for s in range(self.seed, self.seed + self.runs):
                for arch in self.architectures:
                    out.append(EpisodeTask(study, scenario, arch, s, (), digest))
        return out


def dynamic_extras(task: EpisodeTask) -> dict:
    """The study's extra record fields of a task (from the sampled scene only)."""
    from synsimplex.safety.layer import SafetyConfig
    from synsimplex.sim.scenarios import load_scenario

    config = load_scenario(task.scenario, dict(task.overrides) if task.overrides else None)
    inst = config.sample(task.seed)
    safety = SafetyConfig.for_architecture("ps", **config.safety_overrides())
    kin = crossing_kinematics(inst, a_brake_mps2=safety.a_brake_mps2,
                              latency_s=safety.latency_s(inst.world_config.lidar.spec))
    ob = inst.obstacles[0]
    vx, vy = ob.velocity_xy()
    return {**kin, "static_premises": static_premises(inst), "obstacle_vx_mps": round(vx, 4),
            "obstacle_vy_mps": round(vy, 4)}


def run_dynamic_task(task: EpisodeTask, trace_dir: Path | None = None) -> dict:
    """:func:`~synsimplex.experiments.campaign.run_many` episode function of the dynamic study:
    :func:`~synsimplex.experiments.campaign.run_task` plus :func:`dynamic_extras`."""
    t0 = time.perf_counter()
    record = run_task(task, trace_dir)
    record.update(dynamic_extras(task))
    record["crossing_class"] = crossing_class(record)
    record["wall_s"] = round(time.perf_counter() - t0, 4)
    return record


# ----------------------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------------------
SUBSETS: tuple[str, ...] = ("all", "in_envelope", "out_of_envelope", "static_premises")
CLASSES: tuple[str, ...] = ("no-conflict", "stoppable", "late-entry")


def summarize_dynamic(records: Iterable[Mapping[str, Any]], meta: Mapping[str, Any] | None = None) -> dict:
    """summary.json of the dynamic study: ``{"studies": {study: {arch: {subset: {"collisions":
    rate_cell, "completed": rate_cell, "stopped": n}}, "classes": {arch: {class: rate_cell}}}},
    "in_envelope_collisions": {study: {arch: n}}, "meta": meta}``; subsets = all / in_envelope /
    out_of_envelope / static_premises (everything but the motion inside the envelope)."""
    rows: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    for r in records:
        rows.setdefault(str(r["experiment"]), {}).setdefault(str(r["architecture"]), []).append(r)
    studies: dict[str, Any] = {}
    in_env_coll: dict[str, dict[str, int]] = {}
    for study, by_arch in rows.items():
        entry: dict[str, Any] = {"by_architecture": {}, "classes": {}}
        for arch in sorted(by_arch, key=_arch_key):
            rs = by_arch[arch]
            subsets = {
                "all": rs,
                "in_envelope": [r for r in rs if _truthy(r.get("param_in_envelope"))],
                "out_of_envelope": [r for r in rs if not _truthy(r.get("param_in_envelope"))],
                "static_premises": [r for r in rs if _truthy(r.get("static_premises"))],
            }
            cells = {}
            for name, group in subsets.items():
                k = sum(1 for r in group if _truthy(r.get("collided")))
                done = sum(1 for r in group if _truthy(r.get("completed")))
                stopped = sum(1 for r in group if r.get("end_reason") == "stopped")
                cells[name] = {"collisions": rate_cell(k, len(group)), "completed": rate_cell(done, len(group)),
                               "stopped": stopped}
            entry["by_architecture"][arch] = cells
            entry["classes"][arch] = {}
            for cls in CLASSES:
                group = [r for r in rs if (r.get("crossing_class") or crossing_class(r)) == cls]
                entry["classes"][arch][cls] = rate_cell(sum(1 for r in group if _truthy(r.get("collided"))), len(group))
            in_env_coll.setdefault(study, {})[arch] = cells["in_envelope"]["collisions"]["k"]
        studies[study] = entry
    return {"studies": studies, "in_envelope_collisions": in_env_coll, "meta": dict(meta or {})}


def _cell(c: Mapping[str, Any]) -> str:
    if c["n"] == 0:
        return "–"
    lo, hi = c["ci95"]
    return f"{c['k']}/{c['n']} [{lo:.2f}, {hi:.2f}]"


def dynamic_table_md(summary: Mapping[str, Any]) -> str:
    """table.md of the dynamic study."""
    studies = summary.get("studies", {})
    archs = sorted({a for s in studies.values() for a in s["by_architecture"]}, key=_arch_key)
    head = " | ".join(ARCH_LABELS.get(a, a) for a in archs)
    lines = [
        "# Beyond static obstacles (paper Assumption \"Static Obstacles\")",
        "",
        "Collisions: runs that collided / runs [Wilson 95 % interval]. In-envelope = ego speed ≤ v_max_safe, "
        "obstacle ≥ h_min high and ≥ 1.8 m wide, lanes correct, every obstacle parked or moving straight away "
        "along the road. static premises = all of that except the motion.",
        "",
        f"| scenario | subset | {head} |",
        "|:--|:--|" + "--:|" * len(archs),
    ]
    for study, s in studies.items():
        for subset in SUBSETS:
            cells = [_cell(s["by_architecture"][a][subset]["collisions"]) if a in s["by_architecture"] else "–" for a in archs]
            if all(c == "–" for c in cells):
                continue
            lines.append(f"| {study} | {subset.replace('_', ' ')} | " + " | ".join(cells) + " |")
    lines += ["", "## Route completion / stopped after a brake (all runs)", "", f"| scenario | {head} |",
              "|:--|" + "--:|" * len(archs)]
    for study, s in studies.items():
        cells = []
        for a in archs:
            g = s["by_architecture"].get(a, {}).get("all")
            cells.append(f"{g['completed']['k']} done / {g['stopped']} stopped of {g['completed']['n']}" if g else "–")
        lines.append(f"| {study} | " + " | ".join(cells) + " |")
    lines += ["", "## Collisions by kinematic class (constant-speed ego; see docs/beyond-the-paper.md)", "",
              f"| scenario | class | {head} |", "|:--|:--|" + "--:|" * len(archs)]
    for study, s in studies.items():
        for cls in CLASSES:
            cells = [_cell(s["classes"][a][cls]) if a in s["classes"] else "–" for a in archs]
            if all(c == "–" for c in cells):
                continue
            lines.append(f"| {study} | {cls} | " + " | ".join(cells) + " |")
    from synsimplex.experiments.report import study_meta_footer

    lines += study_meta_footer(summary.get("meta", {}))
    return "\n".join(lines) + "\n"


def write_dynamic_report(out_dir: Path | str, records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Path]:
    """Write summary.json, table.md and runs.csv of the dynamic study (atomic)."""
    from synsimplex.experiments.report import write_study_report

    summary = summarize_dynamic(records, meta)
    return write_study_report(out_dir, records, summary, dynamic_table_md(summary))


__all__ = [
    "CLASSES", "DYNAMIC_SCENARIOS", "DynamicStudy", "SUBSETS", "crossing_class", "crossing_kinematics",
    "dynamic_extras", "dynamic_table_md", "run_dynamic_task", "static_premises", "summarize_dynamic",
    "write_dynamic_report",
]
