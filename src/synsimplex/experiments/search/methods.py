"""Search methods with one interface, ask a batch of points / tell their values (docs/experiments.md
"Falsification by search"): CMA-ES (``cma``), TPE (``optuna``), Latin-hypercube batches
(``scipy.stats.qmc``) and the campaign's own uniform draws (``random``).

Every method is a function of its seed and of the values told: a resumed search asks the same
points again and finds their records in the results file. CMA-ES draws its normal samples from a
private ``RandomState`` (the ``randn`` option), never from numpy's global generator.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

from synsimplex.experiments.search.space import Dimension, SearchError

#: ``--search METHOD`` names, the default first
METHODS: dict[str, str] = {
    "cma": "CMA-ES (pycma), bounded to the unit cube, restarted from a random mean when it converges",
    "tpe": "Tree-structured Parzen estimator (optuna), choices as categorical parameters",
    "lhs": "Latin-hypercube batches (scipy.stats.qmc): space-filling, no feedback",
    "random": "the campaign's own uniform draws (draw i from default_rng([seed, i])): the baseline",
}


def default_batch(n_dims: int) -> int:
    """Points per generation: CMA-ES's default population 4 + floor(3 ln n) for every method, so
    that the methods run the same batches on the executors."""
    import math

    return 4 + int(3 * math.log(max(n_dims, 2)))


class CmaMethod:
    """pycma's ``CMAEvolutionStrategy`` on [0, 1]^n from the cube's centre, step size ``sigma0``;
    a converged run (``es.stop()``) restarts from a random mean (a dimension is padded when n = 1:
    pycma needs two)."""

    def __init__(self, dims: Sequence[Dimension], batch: int, seed: int, sigma0: float = 0.3) -> None:
        import numpy as np

        self.n, self.batch, self.sigma0 = len(dims), batch, sigma0
        self._rs = np.random.RandomState(seed)
        self._es = self._start([0.5] * max(self.n, 2), seed)
        self._asked: list[Any] = []
        self.restarts = 0

    def _start(self, x0: Sequence[float], seed: int) -> Any:
        import cma

        opts = {"bounds": [0.0, 1.0], "popsize": self.batch, "randn": self._rs.randn, "seed": seed + 1,
                "verbose": -9, "verb_log": 0, "verb_disp": 0}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return cma.CMAEvolutionStrategy(list(x0), self.sigma0, opts)

    def ask(self) -> list[list[float]]:
        if self._es.stop():
            self.restarts += 1
            self._es = self._start(list(self._rs.uniform(size=max(self.n, 2))), self.restarts)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._asked = self._es.ask()
        return [[float(x) for x in p[: self.n]] for p in self._asked]

    def tell(self, points: Sequence[Sequence[float]], values: Sequence[float]) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._es.tell(self._asked, list(values))


class TpeMethod:
    """optuna's TPE sampler (seeded; ``constant_liar`` so the points of one batch differ), the first
    batch uniform; a range is a float in [0, 1], a choice a categorical of its option indices."""

    def __init__(self, dims: Sequence[Dimension], batch: int, seed: int) -> None:
        import optuna
        from optuna.distributions import CategoricalDistribution, FloatDistribution

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.batch, self.dims = batch, list(dims)
        self._dists = {f"x{k}": (FloatDistribution(0.0, 1.0) if d.kind == "uniform"
                                 else CategoricalDistribution(list(range(d.options))))
                       for k, d in enumerate(self.dims)}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # experimental-feature warnings of multivariate / constant_liar
            sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=batch, multivariate=True,
                                                 constant_liar=True)
        self._study = optuna.create_study(direction="minimize", sampler=sampler)
        self._trials: list[Any] = []

    def ask(self) -> list[list[float]]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._trials = [self._study.ask(self._dists) for _ in range(self.batch)]
        out = []
        for t in self._trials:
            out.append([float(t.params[f"x{k}"]) if d.kind == "uniform" else (t.params[f"x{k}"] + 0.5) / d.options
                        for k, d in enumerate(self.dims)])
        return out

    def tell(self, points: Sequence[Sequence[float]], values: Sequence[float]) -> None:
        for trial, value in zip(self._trials, values):
            self._study.tell(trial, float(value))


class LhsMethod:
    """Each batch a scrambled Latin hypercube of the unit cube (scipy.stats.qmc, seeded)."""

    def __init__(self, dims: Sequence[Dimension], batch: int, seed: int) -> None:
        from scipy.stats import qmc

        self.batch = batch
        self._sampler = qmc.LatinHypercube(d=len(dims), seed=seed)

    def ask(self) -> list[list[float]]:
        return [[float(x) for x in row] for row in self._sampler.random(self.batch)]

    def tell(self, points: Sequence[Sequence[float]], values: Sequence[float]) -> None:
        pass


class RandomMethod:
    """The campaign's own draws: ``None`` points, i.e. draw i from ``default_rng([seed, i])``."""

    def __init__(self, dims: Sequence[Dimension], batch: int, seed: int) -> None:
        self.batch = batch

    def ask(self) -> list[None]:
        return [None] * self.batch

    def tell(self, points: Sequence[Any], values: Sequence[float]) -> None:
        pass


def make_method(name: str, dims: Sequence[Dimension], batch: int, seed: int) -> Any:
    """The method ``name`` (SearchError naming the choices otherwise)."""
    classes = {"cma": CmaMethod, "tpe": TpeMethod, "lhs": LhsMethod, "random": RandomMethod}
    if name not in classes:
        raise SearchError(f"--search: unknown method {name!r} (choose from {', '.join(METHODS)})")
    return classes[name](dims, batch, seed)
