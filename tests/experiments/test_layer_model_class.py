"""An obstacle class stated as the layer's obstacle model (boundary ``obstacle_classes`` with
``layer_model: true``; issue 18 "the obstacle model stated and chosen"): the draw's envelope is the
class's own — v_max_safe, d_det, the in-envelope label — so the graded boundary campaign tests the
pedestrian-sized target inside its guarantee instead of outside the car's. The mutant is the same
draw with the class not stated (the layer keeps its 1.8 m car model): it drives at the car's speed
and collides."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from synsimplex.experiments.campaign_spec import CampaignError, spec_from_dict

SPEC = Path(__file__).resolve().parents[2] / "examples" / "campaigns" / "boundary_graded_ss.yaml"


def _specs():
    data = yaml.safe_load(SPEC.read_text())
    classes = data["boundary"]["obstacle_classes"]
    assert [c["name"] for c in classes] == ["car", "pedestrian"] and classes[1]["layer_model"] is True
    stated = spec_from_dict(data)
    classes[1]["layer_model"] = False
    return stated, spec_from_dict(data)


def test_layer_model_needs_the_model_it_states():
    data = yaml.safe_load(SPEC.read_text())
    data["boundary"]["obstacle_classes"] = [{"name": "ped", "width_m": 0.5, "layer_model": True}]
    with pytest.raises(CampaignError, match="layer_model needs width_m and height_m"):
        spec_from_dict(data)


def test_a_stated_class_moves_the_envelope_and_leaves_every_other_draw_as_it_was():
    stated, unstated = _specs()
    seen = set()
    for i in range(16):
        pairs, ctx = stated.draw_with_context(i)
        keys = [k for k, _ in pairs if k.startswith("safety.")]
        assert len(keys) == len(set(keys)), f"draw {i}: a layer setting given twice"
        values = dict(pairs)
        if values.get("obstacles.0.width_m") != "0.5":
            # the class is drawn first, from the same generator: car draws are the same draws
            assert pairs == unstated.draw(i), i
            seen.add("car")
            continue
        seen.add("pedestrian")
        assert values["safety.obstacle_width_m"] == "0.5" and ctx.width_m == pytest.approx(0.5)
        # h_min at the cell edge of the stated 1.5 m, the obstacle just above it (not at 1.5 m)
        h_min = float(values["safety.h_min_m"])
        assert h_min <= 1.5 and float(values["obstacles.0.height_m"]) - h_min <= 0.02 + 1e-9
        # the envelope is the pedestrian's: slower than the car's for the same sensor
        _, car_ctx = unstated.draw_with_context(i)
        assert ctx.v_max_safe_mps < car_ctx.v_max_safe_mps
        assert float(values["ego.cruise_speed_mps"]) <= ctx.v_max_safe_mps
    assert seen == {"car", "pedestrian"}


@pytest.mark.parametrize("draw", [2, 10])  # carla-64 at 10 Hz, hdl64 at 20 Hz; replay (must brake)
def test_a_pedestrian_in_its_stated_envelope_stops_and_unstated_collides(draw):
    from synsimplex.experiments.campaign_tasks import run_task

    stated, unstated = _specs()
    inside = run_task(stated.draw_tasks(draw, resolve=False)[0])
    assert inside["param_fault"] == "replay" and inside["overrides"]["obstacles.0.width_m"] == "0.5"
    assert inside["param_in_envelope"] and inside["end_reason"] == "stopped" and not inside["collided"]
    assert 0.0 < inside["stop_gap_m"] < 5.0  # at the edge (3.82 m and 2.62 m measured)
    outside = run_task(unstated.draw_tasks(draw, resolve=False)[0])
    assert not outside["param_in_envelope"]  # 0.5 m is narrower than the car model
    assert outside["collided"], outside["end_reason"]
