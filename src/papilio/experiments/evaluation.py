"""Evaluating a generation: every weight vector flies once, on one machine or many.

``LocalExecutor`` runs a generation as one mujoco.batch.Batch over the
machine's cores; ``RayExecutor`` splits it into chunks of particles, each a
Batch on a Ray worker. A flight depends only on its weights, so both give the
same bits for the same generation.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np

from papilio.compiled import drive
from papilio.config import schema as config
from papilio.config import factory
from papilio.control import controllers
from papilio.flight.flights import Flights
from papilio.flight.record import DISCARD, FlightRecord, SampleSink
from papilio.tasks import fitness


class ExecutorError(ValueError):
    """An executor cannot be made; the message says what is missing."""


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """One generation's results, (particles,) arrays."""

    fitness: np.ndarray
    """H of the run's fitness (eq. 5 on the paper's scale, or cruise); -inf for
    numerical failures."""
    steps: np.ndarray
    final_x_m: np.ndarray
    terminated: list[str]

    @staticmethod
    def concatenate(parts: list["Evaluation"]) -> "Evaluation":
        return Evaluation(
            fitness=np.concatenate([p.fitness for p in parts]),
            steps=np.concatenate([p.steps for p in parts]),
            final_x_m=np.concatenate([p.final_x_m for p in parts]),
            terminated=[t for p in parts for t in p.terminated])


@functools.lru_cache(maxsize=4)
def config_for(config_toml: str) -> config.RunConfig:
    """The RunConfig of a config's TOML text, parsed once per process."""
    import tomllib

    return config.from_dict(tomllib.loads(config_toml))


@functools.lru_cache(maxsize=4)
def flights_for(config_toml: str, nthread: int) -> Flights:
    """The Flights of a config, built once per process (workers reuse theirs)."""
    run_config = config_for(config_toml)
    butterfly, curve = factory.build(run_config)
    return factory.flights_of(run_config, butterfly, curve, nthread=nthread)


@functools.lru_cache(maxsize=4)
def compiled_for(config_toml: str, variant: str, nthread: int) -> drive.CompiledFlights:
    """The CompiledFlights of a config and fitness variant, built once per process."""
    run_config = config_for(config_toml)
    return drive.CompiledFlights(flights_for(config_toml, nthread), run_config.controller,
                                 variant, run_config.cruise, nthread=nthread)


def fitness_for(config_toml: str, variant: str
                ) -> fitness.Eq5 | fitness.Cruise | fitness.Waypoints:
    """The fitness variant (optimize.fitness) for the flights of a config."""
    return factory.fitness_of(config_for(config_toml), variant)


def fly_weights(config_toml: str, weights: np.ndarray, variant: str, nthread: int,
                sink: SampleSink | None = None,
                course_points: np.ndarray | None = None,
                start_velocity_m_s: np.ndarray | None = None
                ) -> tuple[FlightRecord, np.ndarray]:
    """Fly one flight per weight vector (rows of weights) with the config's
    controller; return the record and H of the fitness variant.
    sink: where the samples go (Flights.run); None keeps them in the record.
    course_points: (n, K, 3) each flight's course; start_velocity_m_s: (n, 3)
    each flight's initial velocity (Flights.run)."""
    flights = flights_for(config_toml, nthread)
    controller = controllers.make(config_for(config_toml).controller, weights,
                                  flights.butterfly.butterfly.feather_range_rad)
    score = fitness_for(config_toml, variant)
    record = flights.run(len(weights), controller, score=score, sink=sink,
                         power=score.needs_power, course_points=course_points,
                         start_velocity_m_s=start_velocity_m_s)
    return record, score.flight_fitness(record)


def training_flights(run_config: config.RunConfig, weights: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, int]:
    """The flights that score m weight vectors (rows) on the run's training
    conditions (tasks.TaskParams.training_conditions): (weights, courses or None,
    start velocities or None, per), candidate i flying rows i * per ... i * per +
    per - 1, one per condition (per = 1 without training conditions)."""
    points, velocities = run_config.task.training_conditions(run_config.flight)
    m = len(weights)
    per = next((len(c) for c in (points, velocities) if c is not None), 1)
    return (np.repeat(weights, per, axis=0),
            None if points is None else np.tile(points, (m, 1, 1)),
            None if velocities is None else np.tile(velocities, (m, 1)), per)


def evaluate_chunk(config_toml: str, weights: np.ndarray, variant: str,
                   nthread: int) -> Evaluation:
    """Evaluate weight vectors (rows) in one Batch: in the papilio.drive plugin
    with optimize.compiled, else on the Python path. With task.training_courses
    or task.training_starts, each flies every training condition
    (tasks.TaskParams.training_conditions) and scores its mean H (the first
    one's end and final x stand for it)."""
    run_config = config_for(config_toml)
    m = len(weights)
    weights, points, velocities, per = training_flights(run_config, weights)
    if run_config.optimize.compiled:
        record = compiled_for(config_toml, variant, nthread).run(
            weights, course_points=points, start_velocity_m_s=velocities)
        h = fitness_for(config_toml, variant).flight_fitness(record)
    else:
        record, h = fly_weights(config_toml, weights, variant, nthread,
                                sink=DISCARD, course_points=points,
                                start_velocity_m_s=velocities)
    return Evaluation(fitness=h.reshape(m, per).mean(axis=1),
                      steps=record.steps.reshape(m, per).sum(axis=1),
                      final_x_m=record.final_com_m[::per, 0].copy(),
                      terminated=list(record.terminated[::per]))


class LocalExecutor:
    """A generation as one Batch on this machine's cores."""

    name = "local"

    def __init__(self, nthread: int = 0):
        self.nthread = nthread

    def evaluate(self, config_toml: str, weights: np.ndarray, variant: str) -> Evaluation:
        return evaluate_chunk(config_toml, weights, variant, self.nthread)

    def close(self) -> None:
        pass


class RayExecutor:
    """A generation split over a Ray cluster: chunks of particles, a Batch each.

    Args:
      address: the cluster to join ('auto', 'ray://host:10001', ...); None
        uses the Ray instance this process already started, or starts a local one.
      tasks: how many chunks to split a generation into (default: the
        cluster's CPUs / cpus_per_task, at most one particle per chunk).
      cpus_per_task: CPUs (Batch threads) of each chunk.
    """

    name = "ray"

    def __init__(self, address: str | None = None, tasks: int | None = None,
                 cpus_per_task: int = 1):
        try:
            import ray
        except ImportError:
            raise ExecutorError("the ray executor needs Ray: pip install 'papilio[ray]'") from None
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            ray.init(address=address, log_to_driver=False)
        self.cpus_per_task = cpus_per_task
        if tasks is None:
            tasks = max(1, int(ray.cluster_resources().get("CPU", 1)) // cpus_per_task)
        self.tasks = tasks
        self._remote = ray.remote(num_cpus=cpus_per_task)(evaluate_chunk)

    def evaluate(self, config_toml: str, weights: np.ndarray, variant: str) -> Evaluation:
        chunks = [c for c in np.array_split(weights, min(self.tasks, len(weights))) if len(c)]
        futures = [self._remote.remote(config_toml, chunk, variant, self.cpus_per_task)
                   for chunk in chunks]
        return Evaluation.concatenate(self._ray.get(futures))

    def close(self) -> None:
        """Leave the Ray instance this executor started; keep one it joined."""
        if self._started:
            self._ray.shutdown()


EXECUTORS = ("local", "ray")


def make(name: str, nthread: int = 0, address: str | None = None, **options: Any):
    """An executor by name: 'local' or 'ray'."""
    if name == "local":
        return LocalExecutor(nthread)
    if name == "ray":
        return RayExecutor(address=address, **options)
    raise ExecutorError(f"unknown executor {name!r}; choose one of: {', '.join(EXECUTORS)}")
