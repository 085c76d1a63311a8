"""The two optimisers of fitness evolution: CMA-ES and the paper's mutation as a (1 + lambda) strategy.

Both ask for a generation's candidates, drawn from that generation's own generator
(:func:`generation_rng`), and are told their fitness; ``centre`` is the network kept. A resumed
run replays ask/tell on the saved candidates (:mod:`colony.learning.evolution`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from colony import threads
from colony.learning.evolution_config import EvolutionConfig
from colony.learning.training import mutation_probability
from colony.learning.training_kernels import mutate

__all__ = ["Cmaes", "OnePlusLambda", "generation_rng"]


def generation_rng(config: EvolutionConfig, generation: int) -> np.random.Generator:
    """The generator of generation ``generation``'s samples: SeedSequence child ``(seed, generation, 1)``."""
    return np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(generation, 1)))


class Cmaes:
    """cma's CMAEvolutionStrategy, its samples drawn from the generation's generator."""

    def __init__(self, config: EvolutionConfig, x0: NDArray) -> None:
        import cma

        # A closure, not a bound method: cma may copy its options, and must keep drawing from here.
        source: list[np.random.Generator] = []

        def randn(rows: int, cols: int) -> NDArray:
            return source[-1].standard_normal((rows, cols))

        self._source = source
        options = {"popsize": config.population, "seed": np.nan, "verbose": -9, "randn": randn,
                   "tolfun": 0, "tolfunhist": 0, "tolx": 0, "tolstagnation": 10**9, "maxiter": 10**9}
        self.es = cma.CMAEvolutionStrategy(x0, config.sigma0, options)
        self.config = config

    # cma's linear algebra (the covariance's eigendecomposition) on one BLAS thread: on more it
    # sums in another order, and the run would depend on where it runs.
    def ask(self, generation: int) -> NDArray:
        self._source[:] = [generation_rng(self.config, generation)]
        with threads.one_blas_thread():
            return np.array(self.es.ask())

    def tell(self, candidates: NDArray, fitness: NDArray) -> None:
        with threads.one_blas_thread():
            self.es.tell(list(candidates), (-fitness).tolist())

    @property
    def centre(self) -> NDArray:
        return np.array(self.es.mean, dtype=np.float64)


class OnePlusLambda:
    """The paper's mutation (eq. 6 probability, normal step) as a (1 + lambda) strategy on fitness."""

    def __init__(self, config: EvolutionConfig, x0: NDArray) -> None:
        self.config = config
        self.parent = x0.copy()
        self.base_shortfall: float | None = None
        self.shortfall = 0.0
        self.sigma = config.mutation_fraction * float(np.mean(np.abs(x0))) * math.sqrt(math.pi / 2)

    def ask(self, generation: int) -> NDArray:
        rng = generation_rng(self.config, generation)
        n_w = self.parent.size
        p = 1.0 if self.base_shortfall is None else mutation_probability(
            self.shortfall, self.base_shortfall, n_w, hb=self.config.hb)
        children = np.tile(self.parent, (self.config.population + 1, 1))
        old = np.empty(n_w)
        for child in children[1:]:
            mutate(child, np.arange(n_w, dtype=np.int64), old, p, self.sigma, rng)
        return children

    def tell(self, candidates: NDArray, fitness: NDArray) -> None:
        best = 1 + int(np.argmax(fitness[1:]))
        keep = best if fitness[best] > fitness[0] else 0
        self.parent = candidates[keep].copy()
        self.shortfall = max(self.config.best_fitness - float(fitness[keep]), 0.0)
        if self.base_shortfall is None:
            self.base_shortfall = max(self.config.best_fitness - float(fitness[0]), 1e-12)

    @property
    def centre(self) -> NDArray:
        return self.parent
