"""Episode metrics of the closed-loop evaluation (paper §Evaluation Metrics, Table I; docs/design.md
"Closed loop and experiments").

A *record* is the flat mapping ``EpisodeResult.to_record()`` returns (or an ``EpisodeResult``
itself): ``experiment``, ``architecture``, ``seed``, ``collided``, ``n_collisions``,
``completed``, ``time_s``, ``end_reason`` and the per-episode intervention counts, either as
nested dicts ``interventions`` / ``branches`` or flattened as ``interventions_<level>`` /
``branches_<branch>`` columns (the ``runs.csv`` layout).

Definitions, per group of runs (one experiment × one architecture):

* **CR** (collision rate) = mean over runs of c(τ), the number of ego impacts in run τ
  (the paper's "collisions per run"; 1.0 = every run collided once).
* **TC** (time to completion, s) = mean of t(τ) over the runs that *completed* the route;
  ``None`` when no run completed (Table I prints "N/A").
* **RCR** (route completion rate) = share of runs with τ = 1 (route completed).
* **runs** = number of runs in the group.
* **interventions** = mean count per run of the safety layer's response level
  (``none`` / ``throttle_release`` / ``brake`` / ``speed_cap``), and **branches** = mean count
  per run of Algorithm 1's branch (``accepted`` / ``recomputed`` / ``fallback``), as counted by
  the runner (control ticks at that level / decisions in that branch), and **occurred** = share
  of runs in which each level occurred at least once (``occurred_<level>`` flags; derived from
  the counts when a record has no flags).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from synsimplex.architectures import ARCHITECTURES
from synsimplex.errors import Error
from synsimplex.sim.episode_result import BRANCHES, INTERVENTION_LEVELS  # defined once (re-exported here)

#: Table I row order (paper) extended with the S2M-only and both-links stacks.
#: Table I order of the architectures (the registry's order)
ARCHITECTURE_ORDER = ARCHITECTURES


class MetricsError(Error, ValueError):
    """A record lacks a field the metrics need, or holds an impossible value."""


def as_record(result: Any) -> dict:
    """Return the flat record of ``result`` (an ``EpisodeResult`` or a mapping), as a dict."""
    if isinstance(result, Mapping):
        return dict(result)
    to_record = getattr(result, "to_record", None)
    if callable(to_record):
        return dict(to_record())
    raise MetricsError(f"expected an EpisodeResult or a record mapping, got {type(result).__name__}")


def _flag(record: Mapping, name: str) -> bool:
    value = record.get(name)
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
        return value.strip().lower() in ("true", "1")
    raise MetricsError(f"record field {name!r} must be a boolean, got {value!r} (record {_where(record)})")


def _number(record: Mapping, name: str, *, allow_none: bool = False) -> float | None:
    value = record.get(name)
    if value is None or value == "":
        if allow_none:
            return None
        raise MetricsError(f"record field {name!r} is missing (record {_where(record)})")
    return _non_negative(record, repr(name), value, "a number", "finite and >= 0")


def _non_negative(record: Mapping, label: str, value: Any, kind: str, bound: str) -> float:
    """``value`` as a finite float >= 0, else MetricsError ``record field <label> must be <kind>``
    (not a number) or ``... must be <bound>`` (out of range), naming the value and the record.
    Unlike :func:`synsimplex.validation.check_real` it accepts numeric strings: runs.csv cells."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise MetricsError(f"record field {label} must be {kind}, got {value!r} (record {_where(record)})") from None
    if not math.isfinite(number) or number < 0:
        raise MetricsError(f"record field {label} must be {bound}, got {value!r} (record {_where(record)})")
    return number


def _where(record: Mapping) -> str:
    return "/".join(str(record.get(k, "?")) for k in ("experiment", "architecture", "seed"))


def counts(record: Mapping, prefix: str) -> dict[str, float]:
    """The per-episode counts ``prefix`` (``"interventions"`` or ``"branches"``) of a record.

    Accepts the nested form ``record[prefix] = {name: n}`` and the flat CSV form
    ``record[f"{prefix}_{name}"] = n``; missing names count 0.
    """
    nested = record.get(prefix)
    out: dict[str, float] = {}
    if isinstance(nested, Mapping):
        items = nested.items()
    else:
        head = prefix + "_"
        items = ((k[len(head):], v) for k, v in record.items() if isinstance(k, str) and k.startswith(head))
    for name, value in items:
        out[str(name)] = _non_negative(record, f"{prefix}.{name}", value, "a count", "a count >= 0")
    return out


def counts_raw(record: Mapping, prefix: str) -> dict[str, Any]:
    """The raw values of ``record[prefix]`` (nested) or ``record[f"{prefix}_<name>"]`` (flat)."""
    nested = record.get(prefix)
    if isinstance(nested, Mapping):
        return dict(nested)
    head = prefix + "_"
    return {k[len(head):]: v for k, v in record.items() if isinstance(k, str) and k.startswith(head)}


def n_collisions(record: Mapping) -> float:
    """c(τ): the number of ego impacts of one run; falls back to ``collided`` (0/1) if absent."""
    if record.get("n_collisions") not in (None, ""):
        return float(_number(record, "n_collisions"))
    return 1.0 if _flag(record, "collided") else 0.0


def group_metrics(records: Iterable[Any]) -> dict:
    """CR, TC, RCR, runs and mean interventions / branches per run of one group of runs.

    Returns ``{"CR": float, "TC": float | None, "RCR": float, "runs": int, "collisions": int,
    "completed": int, "interventions": {level: mean}, "branches": {branch: mean},
    "occurred": {level: share of runs}, "end_reasons": {reason: n}}``. An empty group gives CR = RCR = 0.0, TC = None, runs = 0.
    """
    rows = [as_record(r) for r in records]
    n = len(rows)
    collisions = [n_collisions(r) for r in rows]
    completed = [_flag(r, "completed") for r in rows]
    times = [_number(r, "time_s") for r, done in zip(rows, completed) if done]
    interventions = {level: 0.0 for level in INTERVENTION_LEVELS}
    branches = {branch: 0.0 for branch in BRANCHES}
    occurred = {level: 0.0 for level in INTERVENTION_LEVELS}
    end_reasons: dict[str, int] = {}
    for r in rows:
        flags = {k: bool(v) and str(v).lower() not in ("false", "0") for k, v in counts_raw(r, "occurred").items()}
        for name in set(flags) | set(counts(r, "interventions")):
            hit = flags.get(name, counts(r, "interventions").get(name, 0.0) > 0)
            occurred[name] = occurred.get(name, 0.0) + float(hit)
        for name, value in counts(r, "interventions").items():
            interventions[name] = interventions.get(name, 0.0) + value
        for name, value in counts(r, "branches").items():
            branches[name] = branches.get(name, 0.0) + value
        reason = str(r.get("end_reason", ""))
        end_reasons[reason] = end_reasons.get(reason, 0) + 1
    return {
        "CR": (sum(collisions) / n) if n else 0.0,
        "TC": (sum(times) / len(times)) if times else None,
        "RCR": (sum(completed) / n) if n else 0.0,
        "runs": n,
        "collisions": int(sum(collisions)),
        "completed": int(sum(completed)),
        "interventions": {k: (v / n if n else 0.0) for k, v in interventions.items()},
        "branches": {k: (v / n if n else 0.0) for k, v in branches.items()},
        "occurred": {k: (v / n if n else 0.0) for k, v in occurred.items()},
        "end_reasons": dict(sorted(end_reasons.items())),
    }


def _arch_sort_key(arch: str) -> tuple[int, str]:
    return (ARCHITECTURE_ORDER.index(arch), arch) if arch in ARCHITECTURE_ORDER else (len(ARCHITECTURE_ORDER), arch)


def summarize(records: Iterable[Any]) -> dict[str, dict[str, dict]]:
    """Group records by experiment, then architecture, and compute :func:`group_metrics` of each.

    Returns ``{experiment: {architecture: {"CR", "TC", "RCR", "runs", ...}}}`` with the
    architectures in Table I order (``ml, ps, ss-m2s, ss-s2m, ss``, then any other).
    """
    groups: dict[str, dict[str, list[dict]]] = {}
    for result in records:
        r = as_record(result)
        for field in ("experiment", "architecture"):
            if not r.get(field):
                raise MetricsError(f"record field {field!r} is missing (record {_where(r)})")
        groups.setdefault(str(r["experiment"]), {}).setdefault(str(r["architecture"]), []).append(r)
    return {
        exp: {arch: group_metrics(by_arch[arch]) for arch in sorted(by_arch, key=_arch_sort_key)}
        for exp, by_arch in groups.items()
    }
