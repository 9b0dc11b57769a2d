"""The import graph of ``src/synsimplex`` stays layered and acyclic (docs/design.md "Architecture:
layers"): no module cycle, no import from a lower layer to a higher one, no file over 500 lines.

The graph is read from the code with :mod:`ast`, every ``import`` / ``from ... import`` counted
wherever it stands — at the top, inside a function (a lazy import), under ``if TYPE_CHECKING`` —
because each is a dependency a reader has to follow. Relative imports are resolved; ``from PKG
import NAME`` is an edge to the submodule ``PKG.NAME`` when there is one, else to ``PKG`` itself,
or to the submodule that a package's lazy ``_EXPORTS`` table names for ``NAME``. Not seen: modules
loaded by ``importlib`` with a computed name (the lazy package faces), hence the fresh-interpreter
check at the end for the pairs whose cycles were broken.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import synsimplex

PACKAGE = Path(synsimplex.__file__).parent
MAX_LINES = 500

#: the layers, lowest first (docs/design.md: core <- lidar <- safety <- mission / sim <- the rest);
#: the modules at the package root (errors, validation, safe_load, jit, architectures, progress)
#: are layer 0 and import no layer; cli / __main__ stand on top
LAYER = {"core": 1, "lidar": 2, "safety": 3, "mission": 4, "sim": 4, "experiments": 5, "integrations": 5,
         "commands": 5, "replay": 5, "ros2": 5, "cli": 6, "__main__": 6}

#: upward edges that stand today and are not fixed yet (each listed so that no NEW one slips in;
#: remove a row when it is fixed). None: the ten safety -> mission.types edges went when the
#: ML/safety interface types moved to safety/interface.py (mission/types.py re-exports them).
KNOWN_UPWARD: frozenset = frozenset()

#: (lower, higher): cycles that were broken by moving the shared piece down; the lower module must
#: not reach the higher one by any chain of imports
BROKEN_CYCLES = (
    ("synsimplex.lidar.ground_methods", "synsimplex.lidar.ground"),
    ("synsimplex.lidar.annotated_boxes", "synsimplex.lidar.obstacles"),
    ("synsimplex.sim.scenario_placement", "synsimplex.sim.scenario_config"),
    ("synsimplex.integrations.carla_shield.config", "synsimplex.integrations.carla_shield.controls"),
)


def _modules() -> dict[str, Path]:
    mods = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = ("synsimplex",) + path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _lazy_exports(tree: ast.Module) -> dict[str, str]:
    """A package face's ``_EXPORTS = {NAME: "submodule", ...}`` table, if it has one."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets):
            try:
                table = ast.literal_eval(node.value)
            except ValueError:
                return {}
            return {k: v for k, v in table.items() if isinstance(k, str) and isinstance(v, str)}
    return {}


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> Iterator[tuple[str, str | None]]:
    """(imported module, name taken from it or None) of one import statement, absolute."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            yield alias.name, None
        return
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        source = ".".join(base + ([node.module] if node.module else []))
    else:
        source = node.module or ""
    for alias in node.names:
        yield source, alias.name


def import_graph() -> dict[str, set[str]]:
    """module -> the package modules it imports (every import statement, wherever it stands)."""
    mods = _modules()
    trees = {m: ast.parse(p.read_text(), filename=str(p)) for m, p in mods.items()}
    exports = {m: _lazy_exports(t) for m, t in trees.items() if mods[m].name == "__init__.py"}

    def resolve(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, tree in trees.items():
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for source, name in _targets(node, m, mods[m].name == "__init__.py"):
                if not source.startswith("synsimplex"):
                    continue
                if name is not None and f"{source}.{name}" in mods:
                    target = f"{source}.{name}"
                elif name is not None and name in exports.get(source, {}):
                    target = resolve(f"{source}.{exports[source][name]}")
                else:
                    target = resolve(source)
                if target and target != m:
                    graph[m].add(target)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The cycles: strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for w in graph[todo.pop()]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def _layer(module: str) -> int:
    parts = module.split(".")
    return LAYER.get(parts[1], 0) if len(parts) > 1 else 0


GRAPH = import_graph()


def test_the_graph_is_read():
    # the reader finds what is known to be there (so an empty graph cannot pass the tests below)
    assert "synsimplex.lidar.ground_methods" in GRAPH["synsimplex.lidar.ground"]
    assert "synsimplex.lidar.verified_obstacle" in GRAPH["synsimplex.lidar.annotated_boxes"]
    assert "synsimplex.sim.scenario_placement" in GRAPH["synsimplex.sim.scenario_config"]
    assert KNOWN_UPWARD <= {(a, b) for a, bs in GRAPH.items() for b in bs}


def test_no_import_cycle():
    cycles = strongly_connected(GRAPH)
    detail = [[f"{a} -> {b}" for a in c for b in sorted(GRAPH[a]) if b in c] for c in cycles]
    assert cycles == [], f"import cycles (lazy and TYPE_CHECKING imports count): {detail}"


@pytest.mark.parametrize(("lower", "higher"), BROKEN_CYCLES, ids=[p[0].rsplit(".", 1)[1] for p in BROKEN_CYCLES])
def test_broken_cycle_stays_broken(lower, higher):
    assert higher not in reachable(GRAPH, lower), f"{lower} reaches {higher} again (a cycle: {higher} imports it)"


def test_no_upward_layer_edge():
    upward = {(a, b) for a, bs in GRAPH.items() for b in bs if _layer(b) > _layer(a)}
    assert upward - KNOWN_UPWARD == set(), "imports from a lower layer to a higher one"
    assert KNOWN_UPWARD - upward == set(), "fixed: remove these rows from KNOWN_UPWARD"


def test_no_file_over_500_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py") if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}, f"files over {MAX_LINES} lines"


# each lower module of a broken cycle imports and works with its higher one unimportable (in a
# fresh interpreter: here they are loaded already); the ground registry also without numpy (the
# CLI lists the methods without loading the kernels)
_BLOCK = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in {blocked!r}:
            raise ImportError("blocked by the test: " + name)
sys.meta_path.insert(0, Block())
"""
_USE = {
    "synsimplex.lidar.ground_methods": (
        "from synsimplex.lidar.ground_methods import ground_method, methods_help\n"
        "assert ground_method('verified').column_scan and 'noise_aware' in methods_help()\n"),
    "synsimplex.lidar.annotated_boxes": (
        "from synsimplex.lidar.annotated_boxes import AnnotatedBox, covering_obstacle\n"
        "from synsimplex.lidar.verified_obstacle import Obstacle\n"
        "assert covering_obstacle(AnnotatedBox('car', (10.0, 0.0, -1.0), (4.0, 2.0, 1.5), 0.0), []) is None\n"),
    "synsimplex.sim.scenario_placement": (
        "from synsimplex.sim.scenario_placement import _static_or_moving_away\n"
        "from synsimplex.sim.world_config import ObstacleSpec\n"
        "assert _static_or_moving_away(ObstacleSpec(10.0, 0.0, 4.0, 2.0, 1.5, 0.0, 'car', 1))\n"),
    "synsimplex.integrations.carla_shield.config": (
        "from synsimplex.integrations.carla_shield.config import CarlaShieldConfig\n"
        "CarlaShieldConfig()\n"),
}


@pytest.mark.parametrize(("lower", "higher"), BROKEN_CYCLES, ids=[p[0].rsplit(".", 1)[1] for p in BROKEN_CYCLES])
def test_lower_module_works_without_the_higher_one(lower, higher):
    blocked = {higher} | ({"numpy"} if lower.endswith("ground_methods") else set())
    code = _BLOCK.format(blocked=sorted(blocked)) + _USE[lower] + "print('ok')\n"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stdout + result.stderr
