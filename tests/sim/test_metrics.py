"""CR / TC / RCR and intervention means computed by hand (paper §Evaluation Metrics)."""

from __future__ import annotations

import math
import re

import pytest

from synsimplex.sim import metrics
from synsimplex.sim.metrics import MetricsError, counts, group_metrics, summarize


def rec(exp, arch, seed, *, coll=0, done=False, t=10.0, reason=None, iv=None, br=None, flat=False):
    r = {
        "experiment": exp,
        "architecture": arch,
        "seed": seed,
        "collided": coll > 0,
        "n_collisions": coll,
        "completed": done,
        "time_s": t,
        "end_reason": reason or ("completed" if done else ("collision" if coll else "stopped")),
    }
    iv = iv or {}
    br = br or {}
    if flat:
        r.update({f"interventions_{k}": v for k, v in iv.items()})
        r.update({f"branches_{k}": v for k, v in br.items()})
    else:
        r["interventions"] = iv
        r["branches"] = br
    return r


def test_hand_computed_group():
    rows = [
        rec("exp2", "ps", 0, done=True, t=12.0, iv={"none": 100, "brake": 2}),
        rec("exp2", "ps", 1, done=False, t=7.5, iv={"none": 60, "brake": 10}, br={"fallback": 3}),
        rec("exp2", "ps", 2, done=True, t=15.0, iv={"throttle_release": 4}, br={"accepted": 5, "recomputed": 1}),
        rec("exp2", "ps", 3, coll=2, t=5.0, iv={"brake": 1, "speed_cap": 8}),
    ]
    m = group_metrics(rows)
    assert m["runs"] == 4
    assert m["CR"] == pytest.approx(2 / 4)  # collisions per run: (0+0+0+2)/4
    assert m["TC"] == pytest.approx((12.0 + 15.0) / 2)  # completed runs only; 7.5 and 5.0 excluded
    assert m["RCR"] == pytest.approx(2 / 4)
    assert m["collisions"] == 2 and m["completed"] == 2
    assert m["interventions"] == pytest.approx({"none": 160 / 4, "throttle_release": 1.0, "brake": 13 / 4, "speed_cap": 2.0})
    assert m["branches"] == pytest.approx({"accepted": 1.25, "recomputed": 0.25, "fallback": 0.75})
    assert m["end_reasons"] == {"collision": 1, "completed": 2, "stopped": 1}


def test_tc_none_when_nothing_completed_and_ml_exp1_shape():
    rows = [rec("exp1", "ml", s, coll=1, t=4.0 + s) for s in range(10)]
    m = group_metrics(rows)
    assert m["CR"] == 1.0 and m["RCR"] == 0.0 and m["TC"] is None and m["runs"] == 10


def test_flat_csv_form_equals_nested_form():
    kw = dict(done=True, t=9.0, iv={"brake": 3, "none": 7}, br={"accepted": 2})
    nested = group_metrics([rec("e", "ss", 0, **kw)])
    flat = group_metrics([rec("e", "ss", 0, flat=True, **kw)])
    assert nested == flat
    assert counts({"interventions_brake": "3"}, "interventions") == {"brake": 3.0}


def test_strings_from_csv_are_parsed():
    row = {"experiment": "e", "architecture": "ml", "seed": "0", "collided": "False", "n_collisions": "0",
           "completed": "True", "time_s": "10.5", "end_reason": "completed"}
    m = group_metrics([row])
    assert m["TC"] == 10.5 and m["RCR"] == 1.0 and m["CR"] == 0.0


def test_collided_fallback_when_no_count():
    row = rec("e", "ml", 0, coll=1)
    del row["n_collisions"]
    assert group_metrics([row])["CR"] == 1.0


def test_summarize_groups_and_orders_architectures():
    rows = [rec("exp1", a, s, coll=int(a == "ml")) for a in ("ss", "ml", "ps", "ss-s2m", "ss-m2s") for s in range(3)]
    rows += [rec("exp2", "ml", 0, done=True, t=10.53)]
    out = summarize(rows)
    assert list(out) == ["exp1", "exp2"]
    assert list(out["exp1"]) == ["ml", "ps", "ss-m2s", "ss-s2m", "ss"]
    assert out["exp1"]["ml"]["CR"] == 1.0 and out["exp1"]["ps"]["CR"] == 0.0
    assert out["exp2"]["ml"]["TC"] == pytest.approx(10.53)


def test_empty_group():
    m = group_metrics([])
    assert m["runs"] == 0 and m["TC"] is None and m["CR"] == 0.0


@pytest.mark.parametrize(
    "field,value",
    [("completed", "maybe"), ("time_s", -1.0), ("time_s", math.nan), ("n_collisions", "x"), ("collided", None)],
)
def test_bad_record_names_field(field, value):
    row = rec("exp1", "ml", 0, done=True)
    row[field] = value
    if field == "collided":
        del row["n_collisions"]
    with pytest.raises(MetricsError, match=field):
        group_metrics([row])


def test_missing_architecture_is_an_error():
    row = rec("exp1", "", 0)
    with pytest.raises(MetricsError, match="architecture"):
        summarize([row])


def test_episode_result_like_object():
    class Fake:
        def to_record(self):
            return rec("exp2", "ss", 4, done=True, t=11.0)

    assert summarize([Fake()])["exp2"]["ss"]["TC"] == 11.0


def test_occurred_share_from_flags_or_counts():
    a = rec("exp2", "ss-m2s", 0, done=True, iv={"none": 5, "throttle_release": 3}, flat=True)
    a.update({"occurred_none": True, "occurred_throttle_release": True, "occurred_brake": False})
    b = rec("exp2", "ss-m2s", 1, done=True, iv={"none": 5, "brake": 2})  # no flags: derived from counts
    c = rec("exp2", "ss-m2s", 2, done=True, iv={"none": 9}, flat=True)
    c.update({"occurred_none": "True", "occurred_brake": "False"})  # as read back from runs.csv
    m = group_metrics([a, b, c])
    assert m["occurred"]["none"] == 1.0
    assert m["occurred"]["throttle_release"] == pytest.approx(1 / 3)
    assert m["occurred"]["brake"] == pytest.approx(1 / 3)
    assert m["occurred"]["speed_cap"] == 0.0


@pytest.mark.parametrize(
    "record,message",
    [
        ({"time_s": "abc"}, "record field 'time_s' must be a number, got 'abc'"),
        ({"time_s": -0.5}, "record field 'time_s' must be finite and >= 0, got -0.5"),
        ({"interventions": {"brake": "x"}}, "record field interventions.brake must be a count, got 'x'"),
        ({"interventions_brake": -1}, "record field interventions.brake must be a count >= 0, got -1"),
        ({"branches": {"fallback": math.inf}}, "record field branches.fallback must be a count >= 0, got inf"),
    ],
)
def test_number_and_count_errors_name_the_field_the_value_and_the_record(record, message):
    """Numbers and counts share one check (metrics._non_negative); each keeps its own wording, and
    a CSV cell ("3") still counts."""
    row = {"experiment": "exp1", "architecture": "ml", "seed": 7, **record}
    with pytest.raises(MetricsError, match=re.escape(f"{message} (record exp1/ml/7)")):
        if "time_s" in record:
            metrics._number(row, "time_s")
        else:
            counts(row, "interventions" if "interventions" in str(record) else "branches")
    assert counts({"interventions_brake": "3"}, "interventions") == {"brake": 3.0}
