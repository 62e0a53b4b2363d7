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
from typing import Any, ClassVar, Mapping, Protocol

import numpy as np

from papilio import parameters
from papilio.parameters import param


class OptimizerError(ValueError):
    """A bad optimiser name, parameter or state; the message says which."""


MAX_PARTICLES = 100_000
"""Most particles (search.particles)."""
MAX_ITERATIONS = 1_000_000
"""Most generations (search.iterations)."""
MAX_CMAES_WEIGHTS = 4096
"""Most weights CMA-ES searches: it keeps dim x dim matrices (128 MiB each at this size)
and decomposes one every few generations."""


@dataclasses.dataclass(frozen=True)
class SearchParams:
    """The parameters of both optimisers (each uses those it needs)."""

    SECTION: ClassVar[str] = "search"
    """Its config section."""

    particles: int = param(20, unit="", bounds=f"[2, {MAX_PARTICLES}]",
                           source="Ooe et al. (20 particles)", doc="Population size.")
    iterations: int = param(100, unit="", bounds=f"[1, {MAX_ITERATIONS}]",
                            source="Ooe et al. (100 iterations)", doc="Generations.")
    inertia_start: float = param(0.9, unit="", bounds="[0, 100]",
                                 source="Shi & Eberhart (1998)",
                                 doc="PSO inertia weight at the first generation.")
    inertia_end: float = param(0.4, unit="", bounds="[0, 100]", source="Shi & Eberhart (1998)",
                               doc="PSO inertia weight at the last generation (linear decrease).")
    cognitive: float = param(2.0, unit="", bounds="[0, 100]",
                             source="Kennedy & Eberhart (1995)",
                             doc="PSO c1, pull toward the particle's own best.")
    social: float = param(2.0, unit="", bounds="[0, 100]", source="Kennedy & Eberhart (1995)",
                          doc="PSO c2, pull toward the swarm's best.")
    init_range: float = param(1.0, unit="", bounds="(0, 1000]", source="Assumption",
                              doc="Initial positions uniform in [-init_range, init_range] per"
                                  " weight.")
    velocity_clamp: float = param(1.0, unit="", bounds="(0, 1000]",
                                  source="Assumption (half the initial box)",
                                  doc="PSO |velocity| limit per weight and generation.")
    sigma0: float = param(0.5, unit="", bounds="[1e-09, 1000]", source="Assumption",
                          doc="CMA-ES initial step size, in weight units (pycma fails below"
                              " about 1e-300 and above 1e300).")

    def validate(self) -> None:
        parameters.check(self, self.SECTION, OptimizerError)


@dataclasses.dataclass(frozen=True)
class OptimizeParams:
    """Which optimiser, from which seed, on which fitness."""

    SECTION: ClassVar[str] = "optimize"
    """Its config section."""

    optimizer: str = param("pso", unit="", source="Ooe et al. (PSO)",
                           doc="'pso' (the paper's) or 'cmaes'.")
    seed: int = param(0, unit="", bounds="[0, inf)", source="Assumption",
                      doc="Seed of the optimiser's random generator: same seed, same run.")
    fitness: str = param("literal", unit="", source="Ooe et al.'s eq. 5 as printed",
                         doc="What H the optimiser maximises: eq. 5 as printed ('literal'),"
                             " 'corrected' ((1 - |y|) x), 'cruise' or 'waypoints'"
                             " (papilio.tasks.fitness).")
    compiled: bool = param(
        False, unit="", source="Assumption: the reference path",
        doc="Evaluate the flights with the wing drive and network in the papilio.drive plugin"
            " (papilio.compiled.drive.CompiledFlights, the fast path); false: in Python (the"
            " reference, whose bits earlier runs have). The two agree to rounding, which a"
            " flight's chaos then grows.")

    def validate(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise OptimizerError(f"unknown optimizer {self.optimizer!r}; choose one of:"
                                 f" {', '.join(OPTIMIZERS)}")
        parameters.check(self, self.SECTION, OptimizerError)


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
    def from_state(cls, state: dict[str, Any], dim: int, params: SearchParams) -> "PSO":
        """The swarm of state(), checked to be params.particles particles of dim
        weights (see restore)."""
        self = cls.__new__(cls)
        self.params = params
        self.rng = np.random.default_rng()
        try:
            self.rng.bit_generator.state = state["rng"]
        except (KeyError, TypeError, ValueError, OverflowError):
            raise OptimizerError("optimizer.rng is not the state of a PCG64 generator") from None
        swarm = (params.particles, dim)
        self.position = _array(state, "position", swarm)
        self.velocity = _array(state, "velocity", swarm)
        self.personal_best = _array(state, "personal_best", swarm)
        self.personal_best_fitness = _array(state, "personal_best_fitness", swarm[:1],
                                            fitness=True)
        self.best_position = _array(state, "best_position", (dim,))
        self.best_fitness = _fitness(state)
        self.generation = state["generation"]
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
    def from_state(cls, state: dict[str, Any], dim: int, params: SearchParams) -> "CMAES":
        """The strategy of state(), checked to be one of params.particles samples of
        dim weights (see restore)."""
        import cma

        self = cls.__new__(cls)
        self.params = params
        try:
            inner = pickle.loads(base64.b64decode(state["pickle"], validate=True))
            es, asked = inner["es"], inner["asked"]
        except Exception:  # unpickling garbage raises about any error type
            raise OptimizerError("optimizer.pickle is not a pickled CMA-ES strategy") from None
        if not isinstance(es, cma.CMAEvolutionStrategy):
            raise OptimizerError("optimizer.pickle is not a pickled CMA-ES strategy")
        mean = np.asarray(getattr(es, "mean", None), dtype=object)
        sigma = getattr(es, "sigma", None)
        if (getattr(es, "N", None) != dim or getattr(es, "popsize", None) != params.particles
                or mean.shape != (dim,)):
            raise OptimizerError(f"optimizer.pickle holds a strategy of {getattr(es, 'N', '?')}"
                                 f" weights and {getattr(es, 'popsize', '?')} samples; the run"
                                 f" needs {dim} and {params.particles}")
        if not (_finite(mean) and (parameters.finite(sigma) or isinstance(sigma, np.floating))
                and np.isfinite(sigma) and sigma > 0):
            raise OptimizerError("optimizer.pickle holds a strategy whose mean or step size is"
                                 " not finite")
        if asked is not None:
            asked = _array({"asked": asked}, "asked", (params.particles, dim), "optimizer.pickle")
        self.es, self._asked = es, asked
        self.best_position = _array(state, "best_position", (dim,))
        self.best_fitness = _fitness(state)
        self.generation = state["generation"]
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
    check(name, dim, params)
    return OPTIMIZERS[name](dim, params, seed, start)


def check(name: str, dim: int, params: SearchParams) -> None:
    """Raise OptimizerError if optimiser name cannot search dim weights under params
    (CMA-ES: at most MAX_CMAES_WEIGHTS)."""
    params.validate()
    if name == "cmaes" and dim > MAX_CMAES_WEIGHTS:
        raise OptimizerError(f"CMA-ES searches at most {MAX_CMAES_WEIGHTS:,} weights (it keeps"
                             f" {dim:,} x {dim:,} matrices); this network has {dim:,}: choose"
                             " optimize.optimizer = 'pso' or a smaller controller.hidden")


def restore(state: dict[str, Any], dim: int, params: SearchParams) -> Optimizer:
    """An optimiser from its state(), checked against the run it continues: dim
    weights, params its [search] settings.

    Raises:
      OptimizerError: naming the first field of the state (optimizer.NAME) that is
        missing, of another shape than the run's, or not finite (a fitness may be
        -inf, a failure's), or settings other than params.
    """
    if not isinstance(state, dict):
        raise OptimizerError("optimizer is not a table of the optimiser's state")
    name = state.get("optimizer")
    if not isinstance(name, str) or name not in OPTIMIZERS:
        raise OptimizerError(f"optimizer names unknown optimizer {parameters.shown(name)}")
    saved = state.get("params")
    if not isinstance(saved, dict) or set(saved) - set(parameters.declared(SearchParams)):
        raise OptimizerError("optimizer.params is not a table of [search] settings")
    try:
        settings = SearchParams(**saved)
    except TypeError:
        raise OptimizerError("optimizer.params is not a table of [search] settings") from None
    if settings != params:
        raise OptimizerError("optimizer.params are not the run's [search] settings")
    generation = state.get("generation")
    if not (_is_integer(generation) and 0 <= generation <= params.iterations):
        raise OptimizerError(f"optimizer.generation must be an integer from 0 to"
                             f" {params.iterations}, got {parameters.shown(generation)}")
    return OPTIMIZERS[name].from_state(state, dim, params)


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _finite(values: np.ndarray) -> bool:
    """Whether every entry of an object array is a finite real number."""
    return all(parameters.finite(v) or (isinstance(v, np.floating) and np.isfinite(v))
               for v in values.ravel())


def _array(state: dict[str, Any], key: str, shape: tuple[int, ...],
           where: str | None = None, fitness: bool = False) -> np.ndarray:
    """state[key] as a float array of shape, finite (a fitness: -inf allowed, a
    failure's); raises OptimizerError naming optimizer.key (or where) otherwise."""
    where = where or f"optimizer.{key}"
    if key not in state:
        raise OptimizerError(f"{where} is missing")
    try:
        values = np.array(state[key], dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise OptimizerError(f"{where} is not an array of numbers") from None
    if values.shape != shape:
        raise OptimizerError(f"{where} has shape {values.shape}; the run needs {shape}")
    if not (np.all(np.isfinite(values) | (values == -np.inf)) if fitness
            else np.all(np.isfinite(values))):
        raise OptimizerError(f"{where} holds numbers that are not finite")
    return values


def _fitness(state: dict[str, Any]) -> float:
    """state's best_fitness: a number, finite or -inf (no flight scored yet)."""
    value = state.get("best_fitness")
    if not (parameters.finite(value) or value == -math.inf):
        raise OptimizerError(f"optimizer.best_fitness must be a finite number or -inf, got"
                             f" {parameters.shown(value)}")
    return float(value)
