"""core/ is domain-agnostic: it must not import the AV, LiDAR, mission or simulator packages."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import synsimplex.core

# synsimplex.architectures is the AV closed-loop registry (ps, ss-m2s, ...): not core's concern
FORBIDDEN = ("synsimplex.lidar", "synsimplex.safety", "synsimplex.mission", "synsimplex.sim", "synsimplex.architectures")
CORE = Path(synsimplex.core.__file__).parent


def test_importing_core_loads_no_av_module():
    code = (
        "import sys, synsimplex.core, synsimplex.core.arbiter, synsimplex.core.faultgraph, synsimplex.core.actions\n"
        f"bad = sorted(m for m in sys.modules if m.startswith({FORBIDDEN!r}))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_no_import_statement_in_core_names_an_av_package():
    for path in CORE.rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert not name.startswith(FORBIDDEN), f"{path.name} imports {name}"
