"""``SafetyConfig.speed_cap_margin_mps`` is deprecated and has no effect (safety/config.py): it is
still accepted — in code, in a scenario's ``safety`` section, as ``--set safety.speed_cap_margin_mps``
— checked as before, never warned about, and nothing reads it."""

from __future__ import annotations

import ast
import warnings
from pathlib import Path

import pytest

import synsimplex
from synsimplex.safety.config import SafetyConfig, SafetyConfigError

FIELD = "speed_cap_margin_mps"
PACKAGE = Path(synsimplex.__file__).parent


def test_accepted_and_checked_as_before_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert SafetyConfig(speed_cap_margin_mps=2.0).speed_cap_margin_mps == 2.0
        assert SafetyConfig().speed_cap_margin_mps == 0.5
    with pytest.raises(SafetyConfigError, match=FIELD):
        SafetyConfig(speed_cap_margin_mps=-1.0)


def test_no_module_but_the_config_names_it():
    readers = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            named = ((isinstance(node, ast.Attribute) and node.attr == FIELD)
                     or (isinstance(node, ast.Name) and node.id == FIELD)
                     or (isinstance(node, ast.keyword) and node.arg == FIELD)
                     or (isinstance(node, ast.Constant) and isinstance(node.value, str) and FIELD in node.value))
            if named:
                readers.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    # config.py: the field, its docstring and its range check (getattr by name would show as a string)
    assert readers and all(r.startswith("safety/config.py:") for r in readers), readers


@pytest.mark.parametrize("name", ["exp1_in_lane/ss/0"])  # a governor cap lowered by the margin moves it
@pytest.mark.parametrize("margin", [0.0, 5.0])
def test_a_set_override_loads_and_leaves_the_golden_episode_unchanged(name, margin):
    from tests.sim import golden

    entry = next(e for e in golden.episodes() if e["name"] == name)
    entry = dict(entry, overrides=entry["overrides"] + [[f"safety.{FIELD}", margin]])
    assert golden.run(entry)["digest"] == golden.load()[name]["digest"]
