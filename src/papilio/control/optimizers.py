"""Optimisers of a weight vector, maximising a fitness: PSO and CMA-ES.

Both speak ask/tell: ask() gives the positions to evaluate this generation,
tell(fitness) takes their fitness (maximised; -inf for failures) and returns
the generation's record. state() and from_state() carry everything, random
generator included, so a run resumed from a checkpoint continues bit for bit.
"""

from __future__ import annotations

import base64
import dataclasses
import math
import pickle
from typing import Any, Mapping, Protocol

import numpy as np


class OptimizerError(ValueError):
    """A bad optimiser name, parameter or state; the message says which."""


@dataclasses.dataclass(frozen=True)
class SearchParams:
    """The parameters of both optimisers (each uses those it needs)."""

    particles: int = 20
    """Population size. Source: Ooe et al. (20 particles)."""
    iterations: int = 100
    """Generations. Source: Ooe et al. (100 iterations)."""
    inertia_start: float = 0.9
    """PSO inertia weight at the first generation. Source: Shi & Eberhart (1998)."""
    inertia_end: float = 0.4
    """PSO inertia weight at the last generation (linear decrease). Source: Shi & Eberhart."""
    cognitive: float = 2.0
    """PSO c1, pull toward the particle's own best. Source: Kennedy & Eberhart (1995)."""
    social: float = 2.0
    """PSO c2, pull toward the swarm's best. Source: Kennedy & Eberhart (1995)."""
    init_range: float = 1.0
    """Initial positions uniform in [-init_range, init_range] per weight. Assumption."""
    velocity_clamp: float = 1.0
    """PSO |velocity| limit per weight and generation. Assumption (half the initial box)."""
    sigma0: float = 0.5
    """CMA-ES initial step size, in weight units. Assumption."""

    def validate(self) -> None:
        if not (isinstance(self.particles, int) and self.particles >= 2):
            raise OptimizerError(f"search.particles must be an integer >= 2, got"
                                 f" {self.particles!r}")
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise OptimizerError(f"search.iterations must be an integer >= 1, got"
                                 f" {self.iterations!r}")
        for name in ("inertia_start", "inertia_end", "cognitive", "social"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise OptimizerError(f"search.{name} must be a number >= 0, got {value!r}")
        for name in ("init_range", "velocity_clamp", "sigma0"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise OptimizerError(f"search.{name} must be a number > 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class OptimizeParams:
    """Which optimiser, from which seed, on which fitness."""

    optimizer: str = "pso"
    """'pso' (the paper's) or 'cmaes'."""
    seed: int = 0
    """Seed of the optimiser's random generator: same seed, same run."""
    fitness: str = "literal"
    """Eq. 5 as printed ('literal', the paper's) or 'corrected' ((1 - |y|) x)."""
    compiled: bool = False
    """Evaluate the flights with the wing drive and network in the papilio.drive
    plugin (papilio.drive.CompiledFlights, the fast path); False: in Python (the
    reference, whose bits earlier runs have). The two agree to rounding, which
    a flight's chaos then grows."""

    def validate(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise OptimizerError(f"unknown optimizer {self.optimizer!r}; choose one of:"
                                 f" {', '.join(OPTIMIZERS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise OptimizerError(f"optimize.seed must be an integer >= 0, got {self.seed!r}")


class Optimizer(Protocol):
    name: str
    generation: int
    best_position: np.ndarray
    best_fitness: float

    def ask(self) -> np.ndarray:
        """(particles, dim) positions to evaluate now."""
        ...

    def tell(self, fitness: np.ndarray) -> dict[str, Any]:
        """Take the asked positions' fitness (particles,); return the generation's record."""
        ...

    def state(self) -> dict[str, Any]:
        """Everything needed to continue, JSON-ready."""
        ...


def _floats(array: np.ndarray) -> list:
    return np.asarray(array, dtype=float).tolist()


class PSO:
    """Global-best particle swarm with a linearly decreasing inertia weight.

    Kennedy & Eberhart's PSO with Shi & Eberhart's inertia weight, synchronous:
    a whole generation is evaluated, then the bests are updated, then every
    particle moves,

        v <- w v + c1 r1 (p - x) + c2 r2 (g - x),  |v_d| <= v_max,   x <- x + v,

    with r1, r2 uniform in [0, 1) drawn per particle and per dimension, p the
    particle's best position, g the swarm's, and w going linearly from
    inertia_start to inertia_end over the iterations.
    """

    name = "pso"

    def __init__(self, dim: int, params: SearchParams, seed: int,
                 start: np.ndarray | None = None):
        params.validate()
        self.params = params
        self.rng = np.random.default_rng(seed)
        n, r, vmax = params.particles, params.init_range, params.velocity_clamp
        self.position = self.rng.uniform(-r, r, (n, dim))
        if start is not None:  # a swarm about the given weights
            self.position += start
        self.velocity = self.rng.uniform(-vmax, vmax, (n, dim))
        self.personal_best = self.position.copy()
        self.personal_best_fitness = np.full(n, -np.inf)
        self.best_position = self.position[0].copy()
        self.best_fitness = -np.inf
        self.generation = 0

    def inertia(self, generation: int) -> float:
        p = self.params
        if p.iterations == 1:
            return p.inertia_start
        return p.inertia_start + (p.inertia_end - p.inertia_start) * generation / (
            p.iterations - 1)

    def ask(self) -> np.ndarray:
        return self.position.copy()

    def tell(self, fitness: np.ndarray) -> dict[str, Any]:
        fitness = np.asarray(fitness, dtype=float)
        if fitness.shape != (len(self.position),):
            raise OptimizerError(f"expected {len(self.position)} fitness values, got"
                                 f" {fitness.shape}")
        improved = fitness > self.personal_best_fitness
        self.personal_best[improved] = self.position[improved]
        self.personal_best_fitness[improved] = fitness[improved]
        leader = int(np.argmax(self.personal_best_fitness))
        if self.personal_best_fitness[leader] > self.best_fitness:
            self.best_fitness = float(self.personal_best_fitness[leader])
            self.best_position = self.personal_best[leader].copy()
        record = {
            "generation": self.generation, "optimizer": self.name,
            "positions": _floats(self.position), "velocities": _floats(self.velocity),
            "fitness": _floats(fitness),
            "personal_best_fitness": _floats(self.personal_best_fitness),
            "best_fitness": self.best_fitness, "best_position": _floats(self.best_position),
            "inertia": self.inertia(self.generation),
        }
        p = self.params
        shape = self.position.shape
        r1, r2 = self.rng.random(shape), self.rng.random(shape)
        self.velocity = (self.inertia(self.generation) * self.velocity
                         + p.cognitive * r1 * (self.personal_best - self.position)
                         + p.social * r2 * (self.best_position - self.position))
        np.clip(self.velocity, -p.velocity_clamp, p.velocity_clamp, out=self.velocity)
        self.position = self.position + self.velocity
        self.generation += 1
        return record

    def state(self) -> dict[str, Any]:
        return {
            "optimizer": self.name, "params": dataclasses.asdict(self.params),
            "rng": self.rng.bit_generator.state, "position": _floats(self.position),
            "velocity": _floats(self.velocity), "personal_best": _floats(self.personal_best),
            "personal_best_fitness": _floats(self.personal_best_fitness),
            "best_position": _floats(self.best_position), "best_fitness": self.best_fitness,
            "generation": self.generation,
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> "PSO":
        self = cls.__new__(cls)
        self.params = SearchParams(**state["params"])
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state["rng"]
        self.position = np.array(state["position"], dtype=float)
        self.velocity = np.array(state["velocity"], dtype=float)
        self.personal_best = np.array(state["personal_best"], dtype=float)
        self.personal_best_fitness = np.array(state["personal_best_fitness"], dtype=float)
        self.best_position = np.array(state["best_position"], dtype=float)
        self.best_fitness = float(state["best_fitness"])
        self.generation = int(state["generation"])
        return self


class CMAES:
    """CMA-ES from pycma (``cma``) behind the same ask/tell, maximising.

    pycma draws its samples with the ``randn`` option, given here a
    RandomState of its own (seeded), so nothing else disturbs it and pickling
    the strategy keeps the generator's state. Failures (-inf) are told to
    pycma as the worst finite fitness of the generation minus 1 (pycma needs
    finite values).
    """

    name = "cmaes"

    def __init__(self, dim: int, params: SearchParams, seed: int,
                 start: np.ndarray | None = None):
        import cma

        params.validate()
        self.params = params
        random = np.random.RandomState(seed % 2**32)
        mean = np.zeros(dim) if start is None else np.array(start, dtype=float)
        self.es = cma.CMAEvolutionStrategy(mean, params.sigma0, {
            "popsize": params.particles, "verbose": -9,
            "maxiter": params.iterations, "randn": random.randn})
        self._asked: np.ndarray | None = None
        self.best_position = np.zeros(dim)
        self.best_fitness = -np.inf
        self.generation = 0

    def ask(self) -> np.ndarray:
        if self._asked is None:
            self._asked = np.array(self.es.ask(), dtype=float)
        return self._asked.copy()

    def tell(self, fitness: np.ndarray) -> dict[str, Any]:
        fitness = np.asarray(fitness, dtype=float)
        asked = self.ask()
        if fitness.shape != (len(asked),):
            raise OptimizerError(f"expected {len(asked)} fitness values, got {fitness.shape}")
        finite = np.isfinite(fitness)
        worst = fitness[finite].min() - 1.0 if finite.any() else -1.0
        self.es.tell(list(asked), list(-np.where(finite, fitness, worst)))
        leader = int(np.argmax(fitness))
        if fitness[leader] > self.best_fitness:
            self.best_fitness = float(fitness[leader])
            self.best_position = asked[leader].copy()
        record = {
            "generation": self.generation, "optimizer": self.name,
            "positions": _floats(asked), "fitness": _floats(fitness),
            "best_fitness": self.best_fitness, "best_position": _floats(self.best_position),
            "sigma": float(self.es.sigma), "mean": _floats(self.es.mean),
        }
        self._asked = None
        self.generation += 1
        return record

    def state(self) -> dict[str, Any]:
        blob = pickle.dumps({"es": self.es, "asked": self._asked})
        return {"optimizer": self.name, "params": dataclasses.asdict(self.params),
                "pickle": base64.b64encode(blob).decode("ascii"),
                "best_position": _floats(self.best_position),
                "best_fitness": self.best_fitness, "generation": self.generation}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> "CMAES":
        self = cls.__new__(cls)
        self.params = SearchParams(**state["params"])
        inner = pickle.loads(base64.b64decode(state["pickle"]))
        self.es, self._asked = inner["es"], inner["asked"]
        self.best_position = np.array(state["best_position"], dtype=float)
        self.best_fitness = float(state["best_fitness"])
        self.generation = int(state["generation"])
        return self


OPTIMIZERS: Mapping[str, type] = {"pso": PSO, "cmaes": CMAES}


def make(name: str, dim: int, params: SearchParams, seed: int,
         start: np.ndarray | None = None) -> Optimizer:
    """A new optimiser by name; start (dim,) centres its first generation on those
    weights (CMA-ES: its mean; PSO: the swarm, start + uniform(-init_range,
    init_range)) instead of on zero."""
    if name not in OPTIMIZERS:
        raise OptimizerError(f"unknown optimizer {name!r}; choose one of:"
                             f" {', '.join(OPTIMIZERS)}")
    if start is not None and np.shape(start) != (dim,):
        raise OptimizerError(f"the start weights have shape {np.shape(start)}; the network"
                             f" needs ({dim},)")
    return OPTIMIZERS[name](dim, params, seed, start)


def restore(state: dict[str, Any]) -> Optimizer:
    """An optimiser from its state()."""
    name = state.get("optimizer")
    if name not in OPTIMIZERS:
        raise OptimizerError(f"checkpoint names unknown optimizer {name!r}")
    return OPTIMIZERS[name].from_state(state)
