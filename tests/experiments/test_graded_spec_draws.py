"""The graded boundary spec states no grade change ahead (``safety.road_grade_change_max: 0``: its
world drives one constant grade per draw), so its draws are the draws of the 10,050-draw acceptance
run (docs/experiments.md), made before crests and sags entered the default d_det: the first 40
draws, that one setting left out, hash as they did at f36408b. With the default road model
stated instead (the mutant), v_max_safe and the reveal distances move and the draws differ."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import yaml

from synsimplex.experiments.campaign_spec import spec_from_dict

SPEC = Path(__file__).resolve().parents[2] / "examples" / "campaigns" / "boundary_graded_ss.yaml"
#: sha256 of json.dumps(spec.draw(i)) for i < 40, examples/campaigns/boundary_graded_ss.yaml at f36408b
DRAWS_AT_F36408B = "4e4447e81ab05842676dadf47b04fc08097c71cdd7ad97550af3f3a310643c03"
KEY = "safety.road_grade_change_max"


def _digest(data: dict, n: int = 40) -> str:
    spec = spec_from_dict(data)
    h = hashlib.sha256()
    for i in range(n):
        h.update(json.dumps([p for p in spec.draw(i) if p[0] != KEY]).encode())
    return h.hexdigest()


def test_the_graded_spec_draws_the_acceptance_runs_draws():
    data = yaml.safe_load(SPEC.read_text())
    assert data["set"][KEY] == 0.0
    assert _digest(data) == DRAWS_AT_F36408B


@pytest.mark.slow  # the crest-aware d_det of hdl64 and carla-64 for both classes, cold: ~50 s
def test_with_crests_and_sags_stated_the_draws_move():
    data = yaml.safe_load(SPEC.read_text())
    del data["set"][KEY]
    assert _digest(data, 4) != _digest(yaml.safe_load(SPEC.read_text()), 4)
