"""The config -> model factory: the butterfly, its flapping curve, its flights and
their fitness, built from a validated run config."""

from __future__ import annotations

import numpy as np

from papilio.config import schema as config
from papilio.control import controllers
from papilio.flight.flights import Flights
from papilio.physics import flapping, model
from papilio.tasks import fitness


def build(run_config: config.RunConfig) -> tuple[model.ButterflyModel, flapping.FlappingCurve]:
    """The compiled butterfly and its flapping curve for a validated config."""
    run_config.validate()
    butterfly = model.build(run_config.butterfly, run_config.aero, run_config.servo,
                            timestep_s=run_config.flight.dt_s, look=run_config.look)
    return butterfly, flapping.FlappingCurve.from_params(run_config.flapping)


def flights_of(run_config: config.RunConfig, butterfly: model.ButterflyModel,
               curve: flapping.FlappingCurve, nthread: int = 1) -> Flights:
    """The Flights of a config's butterfly and curve, with its task's course."""
    course = run_config.task.course if run_config.task.flies_course else None
    return Flights(butterfly, curve, run_config.flight, nthread=nthread, course=course)


def fitness_of(run_config: config.RunConfig, name: str | None = None
               ) -> fitness.Eq5 | fitness.Cruise | fitness.Waypoints:
    """The fitness name (default optimize.fitness) of a config's flights."""
    course = run_config.task.course if run_config.task.flies_course else None
    return fitness.make(name or run_config.optimize.fitness, run_config.flight,
                        run_config.cruise, run_config.butterfly.total_mass_kg, course=course)


def controller_of(run_config: config.RunConfig, weights: np.ndarray) -> controllers.Controller:
    """The config's network with weights (n, nweight) or (nweight,), for its butterfly's
    joint ranges (the feathering's, and the abdomen's where it has one)."""
    butterfly = run_config.butterfly
    return controllers.make(run_config.controller, weights, butterfly.feather_range_rad,
                            butterfly.abdomen_range_rad if butterfly.has_abdomen else None)
