"""Timing figures of the assurance core (prints them; no assertions).

    .venv/bin/python benchmarks/bench_core.py [--repeats 5]

1. exact risk P(sink | evidence) on a 20-edge graph (evidence on the roots; then intrinsic faults
   on every node) and on dense graphs (every node feeds every later one);
2. Monte Carlo on a 200-node / 600-edge graph: samples per second;
3. select_action overhead per call for each branch, against a bare call of the verifier.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from synsimplex.core import AutonomyGraph, select_action


def random_stack(n_nodes: int, n_edges: int, seed: int, intrinsic: float = 0.0) -> tuple[AutonomyGraph, list[str]]:
    """A random DAG v0 … v{n-1} (topological order, v{n-1} the unique sink) plus a monitor fed by
    v0, covering a node in the middle, with one independent or upstream M2S proposal."""
    rng = np.random.default_rng(seed)
    names = [f"v{i}" for i in range(n_nodes)]
    edges: set[tuple[int, int]] = set()
    for i in range(n_nodes - 1):  # every node has a child: the last node is the only sink
        edges.add((i, int(rng.integers(i + 1, n_nodes))))
    while len(edges) < n_edges:
        i, j = sorted(int(x) for x in rng.choice(n_nodes, 2, replace=False))
        edges.add((i, j))
    edge_list = [(names[i], names[j], float(rng.uniform(0.1, 0.9))) for i, j in sorted(edges)]
    covered = names[n_nodes // 2]
    nodes = {n: intrinsic for n in names} | {"monitor": 0.0}
    graph = AutonomyGraph(
        nodes, edge_list + [(names[0], "monitor", 0.5)], covered, "monitor", [names[1]], {names[1]: 0.5},
        name=f"random-{n_nodes}n-{n_edges}e",
    )
    roots = [n for n in names if not any(e[1] == n for e in edge_list)]
    return graph, roots


def best_of(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), result


def dense_stack(n_nodes: int, seed: int) -> AutonomyGraph:
    """Every node feeds every later one (maximal reconvergence), intrinsic p = 0.1 everywhere."""
    rng = np.random.default_rng(seed)
    names = [f"v{i}" for i in range(n_nodes)]
    edges = [(names[i], names[j], float(rng.uniform(0.2, 0.8))) for j in range(n_nodes) for i in range(j)]
    return AutonomyGraph({m: 0.1 for m in names} | {"mon": 0.0}, edges, names[1], "mon", name=f"dense-{n_nodes}")


def bench_exact(repeats: int) -> None:
    print("== exact risk (series/parallel reduction, factoring on shared nodes, enumeration of the rest)")
    graph, roots = random_stack(12, 20, seed=0)
    evidence = {r: 1 for r in roots}
    for arch in ("ml", "ps", "ss"):
        dt, r = best_of(lambda a=arch: graph.risk(evidence, a, method="exact"), repeats)
        print(f"  12 nodes / 20 edges, evidence on the {len(roots)} roots, {arch}: {r.n_events:3d} events "
              f"after reduction, p = {r.p:.6f}  {dt * 1e3:8.1f} ms")
    graph, _ = random_stack(12, 20, seed=0, intrinsic=0.02)
    for arch in ("ml", "ps", "ss"):
        dt, r = best_of(lambda a=arch: graph.risk({}, a, method="exact"), repeats)
        print(f"  12 nodes / 20 edges, intrinsic p = 0.02 everywhere, {arch}: {r.n_events:3d} events, "
              f"p = {r.p:.6f}  {dt * 1e3:8.1f} ms")
    for n in (10, 14, 16):
        graph = dense_stack(n, seed=0)
        dt, r = best_of(lambda g=graph: g.risk({}, "ml", method="exact"), max(1, repeats // 2))
        print(f"  dense {n} nodes / {n * (n - 1) // 2} edges, ml: {r.n_events:3d} events, p = {r.p:.6f}  "
              f"{dt * 1e3:8.1f} ms")


def bench_monte_carlo(repeats: int) -> None:
    print("== Monte Carlo (numpy, Wilson 95 % interval)")
    graph, roots = random_stack(200, 600, seed=1, intrinsic=0.01)
    samples = 200_000
    for arch in ("ml", "ss"):
        k = graph.n_events({}, arch)
        dt, r = best_of(lambda a=arch: graph.risk({}, a, method="mc", samples=samples, seed=0), repeats)
        print(f"  200 nodes / 600 edges, {arch}: {k} events, {samples} samples in {dt:.3f} s "
              f"= {samples / dt:,.0f} samples/s; p = {r.p:.4f} [{r.ci_low:.4f}, {r.ci_high:.4f}]")


def bench_select_action(n_calls: int) -> None:
    print("== select_action overhead per call (Algorithm 1, trivial callables)")

    def verify(x: float, a: float) -> bool:
        return a <= x

    def recompute(x: float, g: float) -> float:
        return g

    def to_guardrails(x: float, a: float | None) -> float:
        return x

    cases = {
        "bare verify() call": lambda: verify(1.0, 0.5),
        "accepted": lambda: select_action(1.0, 0.5, verify, recompute, 0.0, to_guardrails),
        "recomputed": lambda: select_action(1.0, 2.0, verify, recompute, 0.0, to_guardrails),
        "fallback (PS, recompute=None)": lambda: select_action(1.0, 2.0, verify, None, 0.0),
    }
    for name, fn in cases.items():
        per_call = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n_calls):
                fn()
            per_call.append((time.perf_counter() - t0) / n_calls)
        print(f"  {name:32s} {statistics.median(per_call) * 1e6:7.2f} µs/call")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="repetitions; the best time is reported")
    parser.add_argument("--calls", type=int, default=20_000, help="select_action calls per measurement")
    args = parser.parse_args()
    bench_exact(args.repeats)
    bench_monte_carlo(max(1, args.repeats // 2))
    bench_select_action(args.calls)


if __name__ == "__main__":
    main()
