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
import tomllib
from typing import Any, Callable

import tomli_w

from papilio.config import presets
from papilio.control import controllers, optimizers
from papilio.flight.params import FlightParams, SimulationError
from papilio.physics import aero, flapping, model, morphology
from papilio.tasks import fitness, registry as tasks


class ConfigError(ValueError):
    """The configuration is invalid; the message names the key."""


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
            flapping.FlappingCurve.from_params(self.flapping).check_within(
                self.butterfly.flap_range_rad)
            morphology.wing_outline(self.butterfly)
            morphology.body_mesh(self.butterfly)
            tasks.check(self)
        except (morphology.MorphologyError, aero.AeroError, model.ModelError,
                flapping.FlappingError, SimulationError, optimizers.OptimizerError,
                fitness.FitnessError, controllers.ControllerError, tasks.TaskError) as error:
            raise ConfigError(str(error)) from None


# How each TOML key maps to a dataclass field: (field, to_field, to_toml).
_Converter = tuple[str, Callable[[Any], Any], Callable[[Any], Any]]


def _degrees_pair(name: str) -> _Converter:
    return (name, lambda v: tuple(math.radians(x) for x in _numbers(v, 2)),
            lambda v: [math.degrees(x) for x in v])


def _degrees(name: str) -> _Converter:
    return (name, lambda v: math.radians(_number(v)), math.degrees)


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError("a number")
    return float(value)


def _numbers(value: Any, n: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise TypeError(f"a list of {n} numbers")
    return tuple(_number(v) for v in value)


def _integer(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError("an integer")
    return value


def _boolean(value: Any) -> bool:
    if not isinstance(value, bool):
        raise TypeError("true or false")
    return value


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError("a string")
    return value


def _integers(value: Any) -> tuple[int, ...]:
    if not isinstance(value, (list, tuple)):
        raise TypeError("a list of integers")
    return tuple(_integer(v) for v in value)


def _strings(value: Any) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)):
        raise TypeError("a list of strings")
    return tuple(_string(v) for v in value)


def _points(value: Any) -> tuple[tuple[float, float, float], ...]:
    try:
        if not isinstance(value, list):
            raise TypeError
        return tuple(_numbers(p, 3) for p in value)
    except TypeError:
        raise TypeError("a list of points [x, y, z] (m)") from None


def _plain(name: str, parse: Callable[[Any], Any], dump: Callable[[Any], Any] = lambda v: v
           ) -> _Converter:
    return (name, parse, dump)


_SECTIONS: dict[str, dict[str, _Converter]] = {
    "butterfly": {
        "body_mass_kg": _plain("body_mass_kg", _number),
        "wing_mass_kg": _plain("wing_mass_kg", _number),
        "wing_length_m": _plain("wing_length_m", _number),
        "body_length_m": _plain("body_length_m", _number),
        "flap_range_deg": _degrees_pair("flap_range_rad"),
        "feather_range_deg": _degrees_pair("feather_range_rad"),
        "hinge_pos_m": _plain("hinge_pos_m", lambda v: _numbers(v, 3), list),
        "planform": _plain("planform", _string),
        "body_profile": _plain("body_profile", _string),
        "wing_rings": _plain("wing_rings", _integer),
        "body_segments": _plain("body_segments", _integer),
    },
    "aero": {
        "model": _plain("model", _string),
        "rho_kg_m3": _plain("rho_kg_m3", _number),
        "cd": _plain("cd", _number),
        "wind_m_s": _plain("wind_m_s", lambda v: _numbers(v, 3), list),
        "lift_coefficients": _plain("lift_coefficients", lambda v: _numbers(v, 4), list),
        "drag_coefficients": _plain("drag_coefficients", lambda v: _numbers(v, 4), list),
        "rotational": _plain("rotational", _boolean),
        "rotational_coefficient": _plain("rotational_coefficient", _number),
        "added_mass": _plain("added_mass", _boolean),
        "chord_m": _plain("chord_m", _number),
        "pose": _plain("pose", _string),
        "momentum": _plain("momentum", _boolean),
    },
    "gust": {
        "kind": _plain("kind", _string),
        "start_s": _plain("start_s", _number),
        "duration_s": _plain("duration_s", _number),
        "velocity_m_s": _plain("velocity_m_s", lambda v: _numbers(v, 3), list),
    },
    "turbulence": {
        "sigma_m_s": _plain("sigma_m_s", _number),
        "length_scale_m": _plain("length_scale_m", _number),
        "seed": _plain("seed", _integer),
        "modes": _plain("modes", _integer),
    },
    "shear": {
        "velocity_m_s": _plain("velocity_m_s", lambda v: _numbers(v, 3), list),
        "reference_height_m": _plain("reference_height_m", _number),
        "roughness_m": _plain("roughness_m", _number),
    },
    "servo": {
        "natural_frequency_rad_s": _plain("natural_frequency_rad_s", _number),
        "damping_ratio": _plain("damping_ratio", _number),
    },
    "flapping": {
        "frequency_hz": _plain("frequency_hz", _number),
        "keyframes": _plain("keyframes", _string),
    },
    "flight": {
        "duration_s": _plain("duration_s", _number),
        "dt_s": _plain("dt_s", _number),
        "control_dt_s": _plain("control_dt_s", _number),
        "record_dt_s": _plain("record_dt_s", _number),
        "altitude_limit_m": _plain("altitude_limit_m", _number),
        "initial_pitch_deg": _degrees("initial_pitch_rad"),
        "initial_velocity_m_s": _plain("initial_velocity_m_s", lambda v: _numbers(v, 3), list),
        "divergence_speed_m_s": _plain("divergence_speed_m_s", _number),
        "stroke_amplitude_rate_per_s": _plain("stroke_amplitude_rate_per_s", _number),
        "stroke_offset_rate_deg_s": _degrees("stroke_offset_rate_rad_s"),
    },
    "optimize": {
        "optimizer": _plain("optimizer", _string),
        "seed": _plain("seed", _integer),
        "fitness": _plain("fitness", _string),
        "compiled": _plain("compiled", _boolean),
    },
    "search": {
        "particles": _plain("particles", _integer),
        "iterations": _plain("iterations", _integer),
        "inertia_start": _plain("inertia_start", _number),
        "inertia_end": _plain("inertia_end", _number),
        "cognitive": _plain("cognitive", _number),
        "social": _plain("social", _number),
        "init_range": _plain("init_range", _number),
        "velocity_clamp": _plain("velocity_clamp", _number),
        "sigma0": _plain("sigma0", _number),
    },
    "controller": {
        "kind": _plain("kind", _string),
        "hidden": _plain("hidden", _integers, list),
        "inputs": _plain("inputs", _strings, list),
        "outputs": _plain("outputs", _strings, list),
        "mirror": _plain("mirror", _boolean),
        "flap_offset_range_deg": _degrees_pair("flap_offset_range_rad"),
        "flap_amplitude_range": _plain("flap_amplitude_range", lambda v: _numbers(v, 2), list),
    },
    "cruise": {
        "target_speed_m_s": _plain("target_speed_m_s", _number),
        "altitude_tolerance_m": _plain("altitude_tolerance_m", _number),
        "speed_tolerance_m_s": _plain("speed_tolerance_m_s", _number),
        "power_scale_w_kg": _plain("power_scale_w_kg", _number),
        "course_tolerance_m": _plain("course_tolerance_m", _number),
    },
    "task": {
        "name": _plain("name", _string),
        "targets_m": _plain("targets_m", _points, lambda v: [list(p) for p in v]),
        "radius_m": _plain("radius_m", _number),
        "training_courses": _plain("training_courses", _integer),
        "course_seed": _plain("course_seed", _integer),
        "training_starts": _plain("training_starts", _integer),
        "start_seed": _plain("start_seed", _integer),
        "start_spread_m_s": _plain("start_spread_m_s", _number),
    },
}


_NESTED = {"gust": "aero", "turbulence": "aero", "shear": "aero"}
"""Sections whose parameters are a field of another section's (aero.gust, ...)."""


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
    unknown = set(table) - set(_SECTIONS) - {"preset"}
    if unknown:
        raise ConfigError(f"unknown config key {sorted(unknown)[0]!r}; allowed top-level keys:"
                          f" preset, {', '.join(_SECTIONS)}")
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
    current = {section: _section(base, section) for section in _SECTIONS}
    for section, converters in _SECTIONS.items():
        given = table.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"[{section}] must be a table of keys")
        changes = {}
        for key, value in given.items():
            if key not in converters:
                raise ConfigError(f"unknown config key {section}.{key}; allowed:"
                                  f" {', '.join(converters)}")
            field, parse, _ = converters[key]
            try:
                changes[field] = parse(value)
            except TypeError as error:
                raise ConfigError(f"{section}.{key} must be {error}, got {value!r}") from None
        values[section] = dataclasses.replace(current[section], **changes)
    for section, owner in _NESTED.items():
        values[owner] = dataclasses.replace(values[owner], **{section: values.pop(section)})
    return dataclasses.replace(base, **values)


def to_dict(config: RunConfig) -> dict[str, Any]:
    """The TOML-shaped dict of config: every key, so a run can be repeated."""
    table: dict[str, Any] = {"preset": config.preset}
    for section, converters in _SECTIONS.items():
        params = _section(config, section)
        table[section] = {key: dump(getattr(params, field))
                          for key, (field, _, dump) in converters.items()}
    return table


def load(path: str | pathlib.Path) -> RunConfig:
    """Read a TOML config file (see from_dict)."""
    path = pathlib.Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except OSError as error:
        raise ConfigError(f"cannot read config {path}: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"config {path} is not valid TOML: {error}") from None
    return from_dict(table)


def dumps(config: RunConfig) -> str:
    """The TOML text of config."""
    header = ("# papilio run configuration: SI units, angles in degrees (*_deg).\n"
              "# Re-run with: papilio fly --config config.toml"
              " (or papilio optimize --config config.toml)\n")
    return header + tomli_w.dumps(to_dict(config))
