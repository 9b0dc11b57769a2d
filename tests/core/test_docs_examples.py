"""The examples in docs/core.md and docs/faultgraph.md run and print what the docs say."""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
import types
from pathlib import Path

import pytest

from synsimplex.cli import main

DOCS = Path(__file__).resolve().parents[2] / "docs"


def blocks(text: str, lang: str) -> list[str]:
    """Fenced code blocks opened with ```lang (``""`` = bare fences), parsed line by line."""
    found, current, inside = [], [], None
    for line in text.splitlines():
        if line.startswith("```"):
            if inside is None:
                inside = line[3:].strip()
                current = []
            else:
                if inside == lang:
                    found.append("\n".join(current) + "\n")
                inside = None
        elif inside is not None:
            current.append(line)
    return found


def test_core_md_drone_example_prints_the_documented_output():
    text = (DOCS / "core.md").read_text()
    code = next(b for b in blocks(text, "python") if "class Autopilot" in b)
    documented = next(b for b in blocks(text, "") if "accepted" in b and "fallback" in b)
    out = io.StringIO()
    module = types.ModuleType("docs_core_example")  # dataclasses look their module up in sys.modules
    sys.modules[module.__name__] = module
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "docs/core.md", "exec"), module.__dict__)
    finally:
        del sys.modules[module.__name__]
    assert out.getvalue().strip() == documented.strip()


def test_faultgraph_md_json_examples_match_the_cli(capsys):
    """Every `synsimplex graph check ... --json` shown with its risk figures in the docs."""
    text = (DOCS / "faultgraph.md").read_text()
    rows = re.findall(r"^\| `(examples/graphs/[\w.-]+)` \| `([^`]*)` \| (\d) \| ([^|]+) \| ([^|]+) \| ([^|]+) \|", text, flags=re.M)
    assert len(rows) >= 6
    for path, evidence, code, ml, ps, ss in rows:
        argv = ["graph", "check", str(DOCS.parent / path), "--json"] + (["--evidence", evidence] if evidence else [])
        assert main(argv) == int(code), path
        risk = json.loads(capsys.readouterr().out)["risk"]
        for arch, shown in (("ml", ml), ("ps", ps), ("ss", ss)):
            assert risk[arch] == pytest.approx(float(shown.strip()), abs=5e-6), (path, evidence, arch)
