"""Run configuration: every parameter of a flight, read from and written to TOML.

A config names a preset (papilio.config.presets: the paper's ooe2009 by default) and
overrides any of its keys: the butterfly's, and the defaults of the
aerodynamics, servos, flapping drive, flight, controller and cruise fitness.
Keys carry their units in their names; angles are in degrees here (the
``*_deg`` keys) and in radians everywhere else. Unknown keys and bad values
raise ConfigError naming the key and what it accepts.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any

import tomli_w

from papilio import files, parameters
from papilio.config import presets
from papilio.control import controllers, optimizers
from papilio.flight.params import FlightParams, SimulationError
from papilio.physics import aero, flapping, looks, model, morphology, wind
from papilio.tasks import fitness, registry as tasks


class ConfigError(ValueError):
    """The configuration is invalid; the message names the key."""


MAX_GENERATION_FLIGHTS = 10_000
"""Most flights of an optimisation's generation: search.particles, each flying
every training condition (task.training_courses x task.training_starts)."""


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything a flight depends on."""

    preset: str = "ooe2009"
    butterfly: morphology.ButterflyParams = dataclasses.field(
        default_factory=lambda: morphology.preset("ooe2009"))
    aero: aero.AeroParams = dataclasses.field(default_factory=aero.AeroParams)
    servo: model.ServoParams = dataclasses.field(default_factory=model.ServoParams)
    flapping: flapping.FlappingParams = dataclasses.field(default_factory=flapping.FlappingParams)
    flight: FlightParams = dataclasses.field(default_factory=FlightParams)
    optimize: optimizers.OptimizeParams = dataclasses.field(
        default_factory=optimizers.OptimizeParams)
    search: optimizers.SearchParams = dataclasses.field(default_factory=optimizers.SearchParams)
    controller: controllers.ControllerParams = dataclasses.field(
        default_factory=controllers.ControllerParams)
    cruise: fitness.CruiseParams = dataclasses.field(default_factory=fitness.CruiseParams)
    task: tasks.TaskParams = dataclasses.field(default_factory=tasks.TaskParams)
    look: looks.LookParams = dataclasses.field(default_factory=looks.LookParams)

    def validate(self) -> None:
        """Check every section; raise ConfigError with the first problem."""
        try:
            self.butterfly.validate()
            self.aero.validate()
            self.servo.validate()
            self.flapping.validate()
            self.flight.validate()
            self.optimize.validate()
            self.search.validate()
            self.controller.validate()
            self.cruise.validate()
            fitness.check(self.optimize.fitness)
            if self.cruise.altitude_tolerance_m > self.flight.altitude_limit_m:
                raise fitness.FitnessError(
                    f"cruise.altitude_tolerance_m ({self.cruise.altitude_tolerance_m} m) must"
                    f" not exceed flight.altitude_limit_m ({self.flight.altitude_limit_m} m)")
            low, high = self.butterfly.feather_range_rad
            if (self.controller.kind == "mlp" and "feathering" in self.controller.outputs
                    and not low < 0 < high):
                raise controllers.ControllerError(
                    "the mlp's feathering output rests at 0 deg, so butterfly.feather_range_deg"
                    f" must hold 0 inside it, got [{math.degrees(low):g},"
                    f" {math.degrees(high):g}] deg")
            if self.controller.moves_abdomen and not self.butterfly.has_abdomen:
                raise controllers.ControllerError(
                    "controller.outputs 'abdomen' needs a butterfly with an abdomen:"
                    " butterfly.abdomen_mass_kg > 0")
            flapping.FlappingCurve.from_params(self.flapping).check_within(
                self.butterfly.flap_range_rad)
            morphology.wing_outline(self.butterfly)
            morphology.body_mesh(self.butterfly)
            self.look.validate()
            tasks.check(self)
            conditions = max(1, self.task.training_courses) * max(1, self.task.training_starts)
            if self.search.particles * conditions > MAX_GENERATION_FLIGHTS:
                raise ConfigError(
                    f"search.particles = {self.search.particles} flying task.training_courses x"
                    f" task.training_starts = {conditions:,} conditions each is"
                    f" {self.search.particles * conditions:,} flights a generation; at most"
                    f" {MAX_GENERATION_FLIGHTS:,}: lower them")
        except (morphology.MorphologyError, aero.AeroError, model.ModelError,
                flapping.FlappingError, SimulationError, optimizers.OptimizerError,
                fitness.FitnessError, controllers.ControllerError, tasks.TaskError,
                wind.WindError, looks.LookError) as error:
            raise ConfigError(str(error)) from None


SECTIONS: dict[str, type] = {params.SECTION: params for params in (
    morphology.ButterflyParams, aero.AeroParams, wind.GustParams, wind.TurbulenceParams,
    wind.ShearParams, model.ServoParams, flapping.FlappingParams, FlightParams,
    optimizers.OptimizeParams, optimizers.SearchParams, controllers.ControllerParams,
    fitness.CruiseParams, tasks.TaskParams, looks.LookParams)}
"""Each config section's parameter dataclass, in the order config.toml writes them;
each section's keys are its declared fields (papilio.parameters)."""

_NESTED = {"gust": "aero", "turbulence": "aero", "shear": "aero"}
"""Sections whose parameters are a field of another section's (aero.gust, ...)."""


@dataclasses.dataclass(frozen=True)
class Key:
    """One TOML key of a section: the field it sets and how its value is read."""

    field: dataclasses.Field
    kind: parameters.Kind

    @property
    def declaration(self) -> parameters.Param:
        return self.field.metadata["param"]


def keys(section: str) -> dict[str, Key]:
    """The TOML keys of a section, in field order."""
    params = SECTIONS[section]
    kinds = parameters.kinds(params)
    return {parameters.key(field): Key(field, kinds[name])
            for name, (field, _) in parameters.declared(params).items()}


def sections() -> dict[str, dict[str, Key]]:
    """Every section's keys, in the order config.toml writes them."""
    return {section: keys(section) for section in SECTIONS}


def _section(config: RunConfig, section: str) -> Any:
    """The parameters of a config section."""
    if section in _NESTED:
        return getattr(getattr(config, _NESTED[section]), section)
    return getattr(config, section)


def controller_from_dict(table: dict[str, Any]) -> controllers.ControllerParams:
    """The [controller] of a TOML-shaped table, checked on its own (without the
    run it belongs to, e.g. the network a best_weights.json names)."""
    params = _apply({"controller": table}, RunConfig()).controller
    try:
        params.validate()
    except controllers.ControllerError as error:
        raise ConfigError(str(error)) from None
    return params


def from_dict(table: dict[str, Any], base: RunConfig | None = None) -> RunConfig:
    """A RunConfig from a TOML-shaped dict; keys not given keep base's values.

    A table that names a preset (papilio.config.presets) starts from it instead of
    base: papilio's defaults with the keys the preset sets, and the table's
    other keys on top; so no key of another preset lingers. A table that names
    a task (task.name) is set up for it (papilio.tasks.registry.apply).
    """
    base = base or RunConfig()
    unknown = set(table) - set(SECTIONS) - {"preset"}
    if unknown:
        raise ConfigError(f"unknown config key {sorted(unknown)[0]!r}; allowed top-level keys:"
                          f" preset, {', '.join(SECTIONS)}")
    if "preset" in table:
        name = table["preset"]
        if not isinstance(name, str):
            raise ConfigError("preset must be a string, one of: " + ", ".join(presets.names()))
        try:
            layer = presets.overlay(name)
        except presets.PresetError as error:
            raise ConfigError(str(error)) from None
        base = _apply(layer, RunConfig(preset=name))
    config = _apply(table, base)
    task = table.get("task", {}).get("name") if isinstance(table.get("task"), dict) else None
    if isinstance(task, str) and task in tasks.TASKS:
        # a table that names a task gets its fitness, and its mlp, gust and course
        # tolerance where it sets none (papilio.tasks.registry.apply)
        explicit = (table.get("optimize") or {}).get("fitness")
        if explicit is not None and explicit != tasks.TASKS[task].fitness:
            raise ConfigError(f"the {task} task scores with optimize.fitness"
                              f" {tasks.TASKS[task].fitness!r}, not {explicit!r}")
        try:
            return tasks.apply(config, task)
        except tasks.TaskError as error:
            raise ConfigError(str(error)) from None
    config.validate()
    return config


def _apply(table: dict[str, Any], base: RunConfig) -> RunConfig:
    """base with the sections of table applied (the 'preset' key aside), unvalidated."""
    values: dict[str, Any] = {}
    current = {section: _section(base, section) for section in SECTIONS}
    for section in SECTIONS:
        given = table.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"[{section}] must be a table of keys")
        declared = keys(section)
        changes = {}
        for key, value in given.items():
            if key not in declared:
                raise ConfigError(f"unknown config key {section}.{key}; allowed:"
                                  f" {', '.join(declared)}")
            field = declared[key].field
            try:
                changes[field.name] = parameters.from_toml(field, declared[key].kind, value)
            except TypeError as error:
                raise ConfigError(f"{section}.{key} must be {error}, got"
                                  f" {parameters.shown(value)}") from None
        values[section] = dataclasses.replace(current[section], **changes)
    for section, owner in _NESTED.items():
        values[owner] = dataclasses.replace(values[owner], **{section: values.pop(section)})
    return dataclasses.replace(base, **values)


def to_dict(config: RunConfig) -> dict[str, Any]:
    """The TOML-shaped dict of config: every key, so a run can be repeated."""
    table: dict[str, Any] = {"preset": config.preset}
    for section in SECTIONS:
        params = _section(config, section)
        table[section] = {key: parameters.to_toml(declared.field,
                                                  getattr(params, declared.field.name))
                          for key, declared in keys(section).items()}
    return table


def read_table(path: str | pathlib.Path) -> dict[str, Any]:
    """The TOML table of a config file, unchecked (at most files.TEXT_BYTES of UTF-8)."""
    return files.read_toml(path, "config", ConfigError)


def load(path: str | pathlib.Path) -> RunConfig:
    """Read a TOML config file (see from_dict)."""
    return from_dict(read_table(path))


def overlay(table: dict[str, Any], base: RunConfig, what: str = "the overlay") -> RunConfig:
    """base with table's keys on top; every key table does not give keeps base's value.

    table may name base's own preset, which changes nothing, but no other: a preset
    starts a config afresh (from_dict), which an overlay must not. what names the
    table in errors ('--config gust.toml').
    """
    if "preset" in table:
        if table["preset"] != base.preset:
            raise ConfigError(
                f"{what} names preset {parameters.shown(table['preset'])}, but the config it"
                f" goes on top of has {base.preset!r}: drop its preset line (a preset starts a"
                " config afresh), or give it as the whole config")
        table = {key: value for key, value in table.items() if key != "preset"}
    try:
        return from_dict(table, base)
    except ConfigError as error:
        raise ConfigError(f"{what}: {error}") from None


def assignment(text: str) -> dict[str, Any]:
    """The table of one SECTION.KEY=VALUE setting (``--set``): VALUE in TOML (4, 1e-4,
    true, [0.0, 0.5, 0.0], "1-cos"); a value that is not TOML but a plain word or path
    (1-cos, quasisteady, my/curve.csv) is taken as a string."""
    key, equals, value = text.partition("=")
    section, dot, name = key.strip().partition(".")
    example = "e.g. --set flight.duration_s=4"
    if not equals or not dot or not name or "." in name:
        raise ConfigError(f"--set {parameters.shown(text)}: give SECTION.KEY=VALUE, {example}")
    if section not in SECTIONS:
        raise ConfigError(f"--set {parameters.shown(text)}: unknown config section"
                          f" {parameters.shown(section)}; allowed: {', '.join(SECTIONS)}")
    value = value.strip()
    try:
        parsed = files.parse_toml(f"value = {value}", "", ConfigError)
    except ConfigError:
        parsed = None
    if parsed is not None and set(parsed) == {"value"}:
        return {section: {name: parsed["value"]}}
    if value and "\n" not in value and value[0] not in "[{\"'" and "=" not in value:
        return {section: {name: value}}
    raise ConfigError(f"--set {parameters.shown(text)}: {parameters.shown(value)} is not a TOML"
                      f" value (a number, true or false, a string, a list); {example}")


def dumps(config: RunConfig) -> str:
    """The TOML text of config."""
    header = ("# papilio run configuration: SI units, angles in degrees (*_deg).\n"
              "# Re-run with: papilio fly --config config.toml"
              " (or papilio optimize --config config.toml)\n")
    return header + tomli_w.dumps(to_dict(config))
