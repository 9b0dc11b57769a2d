"""Golden-episode regression test: every episode of tests/sim/golden.py must reproduce its stored
outcome and trajectory digest exactly. A refactor or speed-up must not change any; a change that
means to change behaviour regenerates the file (``python -m tests.sim.golden --update``) and says
why in its commit."""

from __future__ import annotations

import pytest

from tests.sim import golden

_STORED = golden.load()
_EPISODES = golden.episodes()


def test_golden_set_matches_stored_file():
    assert sorted(e["name"] for e in _EPISODES) == sorted(_STORED), (
        "the golden episode list and golden_episodes.json disagree: regenerate with python -m tests.sim.golden --update")


@pytest.mark.parametrize("entry", _EPISODES, ids=[e["name"] for e in _EPISODES])
def test_golden_episode(entry):
    got = golden.run(entry)
    want = _STORED[entry["name"]]
    if got != want:
        diff = {k: (want.get(k), got[k]) for k in got if want.get(k) != got[k]}
        pytest.fail(f"golden episode {entry['name']} changed (stored, now): {diff}")


def test_digest_sees_a_one_tick_change(monkeypatch):
    """The digest is not blind: perturbing a single tick's command changes it (the mutant)."""
    from synsimplex.sim import runner

    entry = next(e for e in _EPISODES if e["name"] == "exp1_in_lane/ps/0")
    real_step = runner.World.step
    calls = {"n": 0}

    def nudged_step(self):
        calls["n"] += 1
        if calls["n"] == 40:
            self.ego.speed = self.ego.speed + 1e-6
        return real_step(self)

    monkeypatch.setattr(runner.World, "step", nudged_step)
    got = golden.run(entry)
    assert got["digest"] != _STORED[entry["name"]]["digest"]
