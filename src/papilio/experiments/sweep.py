"""Sweeps: one flight per point of a grid or a random sample over config keys.

A sweep spec (TOML) names its axes, config keys with the values they take, and
optional ``[base]`` overrides shared by every point. Each point is a config of
its own (geometry included, so a model of its own) and flies experiment 1
(flapping only, feathering 0), or a given feathering network, once; its figures
(or the reason its config was refused) make one row of the results.

Points fly in worker processes on this machine or as Ray tasks. Nothing is
lost to a kill: each finished point is appended to ``points.jsonl`` (flushed
and synced to disk) as it comes back, a resumed sweep flies only the points the
log lacks (a line cut short by the kill is dropped and its point flown again),
and ``results.csv`` is rewritten from the log, in point order, at the end, so
that a resumed sweep ends with the same table, bit for bit, as one that was
never stopped. Wall times, which differ from run to run, stay out of it
(``timing.csv``).
"""

from __future__ import annotations

import concurrent.futures
import copy
import csv
import dataclasses
import importlib.util
import io
import itertools
import json
import math
import multiprocessing
import os
import pathlib
import re
import threading
import time
import tomllib
from typing import Any, Callable, Iterator

import mujoco
import numpy as np

import papilio
from papilio.config import schema as config
from papilio.config import factory
from papilio.control import controllers
from papilio.experiments import optimization
from papilio.flight import analysis
from papilio.outputs import plots
from papilio.physics import flapping
from papilio.runs import folders as runs

SPEC = "sweep.toml"
LOG = "points.jsonl"
RESULTS = "results.csv"
TIMING = "timing.csv"
SUMMARY = "summary.json"
PLOT = "sweep.png"
KEYFRAMES = "keyframes"
"""Folder of the sweep that holds the keyframe tables of flapping.downstroke_fraction."""

MODES = ("grid", "random")
EXECUTORS = ("local", "ray")
MAX_POINTS = 1_000_000
"""Most points of one sweep (a grid's size is the product of its axes')."""
DOWNSTROKE = ("flapping", "downstroke_fraction")
"""A key of sweeps only: the flapping curve of flapping.stroke_keyframes (two
half-cosine strokes over the butterfly's flapping range, as the default curve
is) with this share of the wingbeat in the downstroke."""
_DERIVED = {DOWNSTROKE: 0.375}
"""The keys of sweeps only, with their values for the default config."""
METRICS = ("sim_time_s", "steps", "final_x_m", "final_y_m", "final_z_m", "min_z_m", "max_z_m",
           "initial_pitch_deg", "final_pitch_deg", "mean_pitch_deg", "min_pitch_deg",
           "max_pitch_deg", "mean_forward_speed_mps", "max_flap_tracking_error_deg", "H")
"""The figures of each point, SI units, angles in degrees (the sweep's metric is one)."""
_SETTINGS = ("mode", "samples", "seed", "metric")
_KEY = re.compile(r"(\w+)\.(\w+)(?:\[(0|[1-9][0-9]*)\])?")


class SweepError(ValueError):
    """A sweep spec or sweep folder cannot be used; the message names the key."""


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept key: explicit values, or low ... high (num values on a grid)."""

    key: str
    """As the spec writes it: 'section.name' or 'section.name[index]'."""
    section: str
    name: str
    index: int | None
    """The entry of a list-valued key (butterfly.hinge_pos_m[0] is x), or None."""
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    num: int | None = None
    """Grid points from low to high, both included (grid mode)."""
    integer: bool = False
    """The key takes integers (drawn as integers in random mode)."""

    def grid(self) -> list:
        """The axis's values on a grid."""
        if self.values is not None:
            return list(self.values)
        return [_plain(v, self.integer) for v in np.linspace(self.low, self.high, self.num)]

    def draw(self, rng: np.random.Generator, samples: int) -> list:
        """samples values drawn uniformly: from values, or within [low, high]."""
        if self.values is not None:
            return [self.values[i] for i in rng.integers(len(self.values), size=samples)]
        if self.integer:
            return [int(v) for v in rng.integers(self.low, self.high, size=samples,
                                                 endpoint=True)]
        return [float(v) for v in rng.uniform(self.low, self.high, size=samples)]


@dataclasses.dataclass(frozen=True)
class Point:
    """One point of a sweep: its axis values and the config overrides they make."""

    index: int
    values: tuple
    """One value per axis, in the spec's order."""
    table: dict
    """Config overrides of the point (the spec's [base] with the axis values set)."""
    stroke: tuple[float, float, float] | None = None
    """For flapping.downstroke_fraction: (fraction, lowest, highest flapping
    angle in deg); the worker writes that curve's keyframes at table's
    flapping.keyframes path."""


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (see load_spec)."""

    mode: str
    axes: tuple[Axis, ...]
    base: dict
    """Config overrides of every point, in the layout of a run config."""
    samples: int | None
    """Points of a random sweep."""
    seed: int
    """Seed of a random sweep's numpy Generator."""
    metric: str
    """The figure sweep.png shows (one of METRICS)."""
    source: str
    """The spec's TOML text, copied into the sweep folder."""

    @property
    def size(self) -> int:
        if self.mode == "random":
            return self.samples
        return math.prod(len(axis.grid()) for axis in self.axes)

    def points(self, out: pathlib.Path) -> list[Point]:
        """Every point in order: a grid's with its last axis varying fastest, a
        random sweep's drawn axis by axis in the spec's order, samples draws each,
        from numpy's default_rng(seed). out: the sweep folder (the home of the
        keyframe tables of flapping.downstroke_fraction)."""
        if self.mode == "grid":
            rows = itertools.product(*(axis.grid() for axis in self.axes))
        else:
            rng = np.random.default_rng(self.seed)
            rows = zip(*(axis.draw(rng, self.samples) for axis in self.axes))
        full = config.to_dict(config.from_dict(self.base))
        keyframes = pathlib.Path(os.path.abspath(out)) / KEYFRAMES
        return [self._point(index, tuple(values), full, keyframes)
                for index, values in enumerate(rows)]

    def _point(self, index: int, values: tuple, full: dict, keyframes: pathlib.Path) -> Point:
        table = copy.deepcopy(self.base)
        fraction = None
        for axis, value in zip(self.axes, values):
            section = table.setdefault(axis.section, {})
            if (axis.section, axis.name) == DOWNSTROKE:
                fraction = value
            elif axis.index is None:
                section[axis.name] = value
            else:
                entries = list(section.get(axis.name, full[axis.section][axis.name]))
                entries[axis.index] = value
                section[axis.name] = entries
        if fraction is None:
            return Point(index, values, table)
        flap_range = table.get("butterfly", {}).get("flap_range_deg",
                                                    full["butterfly"]["flap_range_deg"])
        stroke = None
        if _is_number(fraction) and all(_is_number(v) for v in flap_range):
            stroke = (float(fraction), *(float(v) for v in flap_range))
            table["flapping"]["keyframes"] = str(
                keyframes / f"downstroke_{stroke[0]!r}_range_{stroke[1]!r}_{stroke[2]!r}.csv")
        return Point(index, values, table, stroke)


def load_spec(path: pathlib.Path) -> SweepSpec:
    """Read and check a sweep spec file (see parse_spec)."""
    path = pathlib.Path(path)
    try:
        source = path.read_text()
    except OSError as error:
        raise SweepError(f"cannot read sweep spec {path}: {error.strerror}") from None
    try:
        table = tomllib.loads(source)
    except tomllib.TOMLDecodeError as error:
        raise SweepError(f"sweep spec {path} is not valid TOML: {error}") from None
    return parse_spec(table, source)


def parse_spec(table: dict, source: str = "") -> SweepSpec:
    """Check a sweep spec's TOML tables; every key is checked against the
    config's keys here, before anything runs.

    [sweep]: mode = "grid" (default) or "random" with samples = N and seed = S
    (default 0); metric = one of METRICS (default sim_time_s). [base]: config
    overrides of every point. [axes]: "section.key" or "section.key[index]" =
    {values = [...]} or {low = a, high = b, num = n} (random: {low, high}).

    Raises:
      SweepError: naming the key at fault and what it accepts.
    """
    unknown = sorted(set(table) - {"sweep", "base", "axes"})
    if unknown:
        raise SweepError(f"unknown sweep spec table [{unknown[0]}]; a spec has [sweep], [base]"
                         " and [axes]")
    settings = _table(table, "sweep")
    for key in settings:
        if key not in _SETTINGS:
            raise SweepError(f"unknown sweep setting sweep.{key}; allowed: {', '.join(_SETTINGS)}")
    mode = settings.get("mode", "grid")
    if mode not in MODES:
        raise SweepError(f"sweep.mode must be one of: {', '.join(MODES)}; got {mode!r}")
    samples, seed = settings.get("samples"), settings.get("seed", 0)
    if mode == "random":
        if not _is_integer(samples) or not 1 <= samples <= MAX_POINTS:
            raise SweepError(f"sweep.samples (mode = random) must be an integer in"
                             f" 1 ... {MAX_POINTS:,}; got {samples!r}")
        if not _is_integer(seed) or seed < 0:
            raise SweepError(f"sweep.seed must be an integer >= 0; got {seed!r}")
    elif "samples" in settings or "seed" in settings:
        raise SweepError("sweep.samples and sweep.seed are settings of mode = \"random\";"
                         " a grid takes neither")
    metric = settings.get("metric", "sim_time_s")
    if metric not in METRICS:
        raise SweepError(f"sweep.metric must be one of: {', '.join(METRICS)}; got {metric!r}")
    base = _table(table, "base")
    try:
        full = config.to_dict(config.from_dict(base))
    except config.ConfigError as error:
        raise SweepError(f"[base]: {error}") from None
    given = _table(table, "axes")
    if not given:
        raise SweepError("[axes] is empty: name at least one config key to sweep, e.g."
                         " \"flapping.frequency_hz\" = {low = 8.0, high = 12.0, num = 5}")
    axes = tuple(_axis(key, value, full, mode) for key, value in given.items())
    _check_overlaps(axes)
    spec = SweepSpec(mode, axes, base, samples if mode == "random" else None,
                     seed if mode == "random" else 0, metric, source)
    if spec.size > MAX_POINTS:
        raise SweepError(f"the sweep has {spec.size:,} points; at most {MAX_POINTS:,} are"
                         " allowed: take fewer values per axis")
    return spec


def _table(table: dict, name: str) -> dict:
    value = table.get(name, {})
    if not isinstance(value, dict):
        raise SweepError(f"[{name}] of a sweep spec must be a table")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _plain(value: float, integer: bool) -> int | float:
    """A numpy number as a Python one; a whole number as an int for integer keys."""
    value = float(value)
    return int(value) if integer and value.is_integer() else value


def _config_key(key: str, full: dict) -> tuple[str, str, int | None, Any]:
    """The section, name and index an axis key names, and the value it has in
    the base config (full: its every key); raises SweepError for a key the
    config does not have."""
    match = _KEY.fullmatch(key)
    if not match:
        raise SweepError(f"sweep axis {key!r} must name a config key as section.key or"
                         " section.key[index], e.g. flapping.frequency_hz or"
                         " butterfly.hinge_pos_m[0]")
    section, name, index = match.group(1), match.group(2), match.group(3)
    sections = [s for s, v in full.items() if isinstance(v, dict)]
    if section not in sections:
        raise SweepError(f"unknown sweep axis {key!r}: the config's sections are"
                         f" {', '.join(sections)}")
    derived = {n: v for (s, n), v in _DERIVED.items() if s == section}
    keys = {**full[section], **derived}
    if name not in keys:
        raise SweepError(f"unknown sweep axis {key!r}: [{section}] has the keys"
                         f" {', '.join(keys)}")
    current = keys[name]
    if index is None:
        return section, name, None, current
    if not isinstance(current, list):
        raise SweepError(f"sweep axis {key!r}: {section}.{name} is not a list, so it takes"
                         f" no [index]; sweep {section}.{name}")
    if int(index) >= len(current):
        raise SweepError(f"sweep axis {key!r}: {section}.{name} has {len(current)} entries,"
                         f" so its index is 0 ... {len(current) - 1}")
    return section, name, int(index), current[int(index)]


def _axis(key: str, given: Any, full: dict, mode: str) -> Axis:
    """Check one [axes] entry: its key against the config's (full: every key's
    base value), its values or range for the sweep's mode."""
    section, name, index, current = _config_key(key, full)
    forms = ("{values = [...]} or {low = ..., high = ..., num = ...}" if mode == "grid"
             else "{values = [...]} or {low = ..., high = ...}")
    if not isinstance(given, dict):
        raise SweepError(f"sweep axis {key!r} must be a table: {forms}")
    allowed = ("values", "low", "high", "num") if mode == "grid" else ("values", "low", "high")
    for setting in given:
        if setting not in allowed:
            raise SweepError(f"sweep axis {key!r}: unknown setting {setting!r}; with mode ="
                             f" {mode} an axis is {forms}")
    integer = _is_integer(current)
    if "values" in given:
        values = given["values"]
        if len(given) > 1:
            raise SweepError(f"sweep axis {key!r}: give values or a range, not both")
        if not isinstance(values, list) or not values:
            raise SweepError(f"sweep axis {key!r}: values must be a list of at least one"
                             f" value; got {values!r}")
        return Axis(key, section, name, index, values=tuple(values), integer=integer)
    if isinstance(current, list):
        raise SweepError(f"sweep axis {key!r}: {section}.{name} is a list: give its values as"
                         f" values = [[...], ...], or sweep one entry, e.g. {key}[0]")
    if not _is_number(current):
        raise SweepError(f"sweep axis {key!r}: {section}.{name} is not a number"
                         f" ({current!r}): give its values as values = [...]")
    needed = ("low", "high", "num") if mode == "grid" else ("low", "high")
    missing = [s for s in needed if s not in given]
    if missing:
        raise SweepError(f"sweep axis {key!r}: missing {', '.join(missing)}; it is {forms}")
    low, high = given["low"], given["high"]
    if not (_is_number(low) and _is_number(high) and math.isfinite(low)
            and math.isfinite(high)):
        raise SweepError(f"sweep axis {key!r}: low and high must be finite numbers; got"
                         f" low = {low!r}, high = {high!r}")
    if integer and not (_is_integer(low) and _is_integer(high)):
        raise SweepError(f"sweep axis {key!r}: {section}.{name} takes integers, so low and"
                         f" high must be integers; got low = {low!r}, high = {high!r}")
    if low > high:
        raise SweepError(f"sweep axis {key!r}: the range is empty: low = {low} > high ="
                         f" {high}; it needs low <= high")
    if mode == "random":
        if low == high:
            raise SweepError(f"sweep axis {key!r}: the range is empty: low = high = {low};"
                             " it needs low < high (or values = [...] for one value)")
        return Axis(key, section, name, index, low=low, high=high, integer=integer)
    num = given["num"]
    if not _is_integer(num) or num < 1:
        raise SweepError(f"sweep axis {key!r}: num must be an integer >= 1; got {num!r}"
                         " (an empty range)")
    if (num == 1) != (low == high):
        raise SweepError(f"sweep axis {key!r}: num = {num} with low = {low}, high = {high}:"
                         " one value needs low = high, several need low < high")
    axis = Axis(key, section, name, index, low=low, high=high, num=num, integer=integer)
    if integer and not all(_is_integer(v) for v in axis.grid()):
        raise SweepError(f"sweep axis {key!r}: {section}.{name} takes integers, and"
                         f" {num} values from {low} to {high} are not all whole: choose num"
                         " so that they are, or give values = [...]")
    return axis


def _check_overlaps(axes: tuple[Axis, ...]) -> None:
    """Two axes may not set the same config value (a list and one of its entries,
    or flapping.keyframes and flapping.downstroke_fraction)."""
    seen: dict[tuple[str, str], Axis] = {}
    for axis in axes:
        target = (("flapping", "keyframes") if (axis.section, axis.name) == DOWNSTROKE
                  else (axis.section, axis.name))
        other = seen.get(target)
        if other is not None and (other.index is None or axis.index is None
                                  or other.name != axis.name):
            raise SweepError(f"sweep axes {other.key!r} and {axis.key!r} set the same config"
                             " value: sweep one of them")
        seen.setdefault(target, axis)


def _write_stroke(point: Point) -> None:
    """Write the keyframes of point's flapping.downstroke_fraction (if not there yet)."""
    fraction, low_deg, high_deg = point.stroke
    path = pathlib.Path(point.table["flapping"]["keyframes"])
    if path.exists():
        return
    try:
        phase, angle = flapping.stroke_keyframes(fraction, math.radians(low_deg),
                                                 math.radians(high_deg))
    except flapping.FlappingError as error:
        raise SweepError(f"flapping.{error}") from None
    rows = "".join(f"{float(p)!r},{math.degrees(a)!r}\n" for p, a in zip(phase, angle))
    runs.write_text(path, f"# papilio sweep: flapping.stroke_keyframes({fraction!r},"
                          f" radians({low_deg!r}), radians({high_deg!r})): half-cosine strokes,"
                          f" the downstroke {fraction!r} of the wingbeat\nphase,angle_deg\n"
                          + rows)


def fly_point(point: Point, weights: np.ndarray | None = None) -> dict:
    """Fly one point; returns its log record: the point, status 'ok' with the
    figures of METRICS and the full config, or 'error' with the reason its config
    was refused; and its wall time, s. weights: those of the point's [controller]
    network (the paper's 4-4-1 by default), or None for feathering 0."""
    start = time.perf_counter()
    record: dict[str, Any] = {"index": point.index, "values": list(point.values),
                              "point": point.table, "papilio_version": papilio.__version__}
    try:
        if point.stroke is not None:
            _write_stroke(point)
        run_config = config.from_dict(point.table)
        butterfly, curve = factory.build(run_config)
        flights = factory.flights_of(run_config, butterfly, curve)
        controller = None if weights is None else controllers.make(
            run_config.controller, weights, butterfly.butterfly.feather_range_rad)
        score = factory.fitness_of(run_config)
        stats = analysis.SampleStats()
        flight = flights.run(1, controller, sink=stats, score=score,
                             power=score.needs_power)
    except (ValueError, OSError) as error:  # papilio's errors, MuJoCo's compiler's
        record.update(status="error", error=str(error) or type(error).__name__)
    else:
        summary = analysis.flight_summary(flight, stats=stats)
        figures = {**summary, **stats.pitch_figures(),
                   "H": float(score.flight_fitness(flight)[0])}
        record.update(status="ok", error="", terminated=summary["terminated"],
                      failure=summary["failure"], **{m: figures[m] for m in METRICS},
                      config=config.to_dict(run_config))
    record["wall_s"] = time.perf_counter() - start
    return record


def _watch_parent(parent: int) -> None:
    """End this worker when the sweep's process is gone (killed), rather than
    leave it waiting for points forever."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _stream(points: list[Point], submit: Callable[[Point], Any],
            wait: Callable[[list], tuple[list[dict], list]], ahead: int) -> Iterator[dict]:
    """Each point's record as it comes back, with at most `ahead` points handed
    out and not yet back (so a sweep of any size holds few in memory).
    submit(point) hands a point out; wait(handles) blocks until some are back
    and returns their records and the handles still out."""
    queue = iter(points)
    pending: list = []
    while True:
        pending += [submit(point) for point in itertools.islice(queue, ahead - len(pending))]
        if not pending:
            return
        finished, pending = wait(pending)
        yield from finished


def _fly_local(points: list[Point], weights: np.ndarray | None, processes: int
               ) -> Iterator[dict]:
    """Each point's record as it comes back from a pool of worker processes."""
    pool = concurrent.futures.ProcessPoolExecutor(
        processes, mp_context=multiprocessing.get_context("spawn"),
        initializer=_watch_parent, initargs=(os.getpid(),))

    def wait(futures: list) -> tuple[list[dict], list]:
        finished, pending = concurrent.futures.wait(
            futures, return_when=concurrent.futures.FIRST_COMPLETED)
        try:
            return [future.result() for future in finished], list(pending)
        except concurrent.futures.BrokenExecutor:
            raise SweepError("a worker process died (killed, or out of memory) while flying a"
                             " point; the points logged so far are kept: continue with papilio"
                             " sweep --resume, which flies the others again") from None

    try:
        yield from _stream(points, lambda point: pool.submit(fly_point, point, weights), wait,
                           2 * processes)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _fly_ray(points: list[Point], weights: np.ndarray | None, address: str | None
             ) -> Iterator[dict]:
    """Each point's record as it comes back from a Ray task (one CPU each)."""
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(address=address, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(fly_point)

        def wait(tasks: list) -> tuple[list[dict], list]:
            finished, pending = ray.wait(tasks, num_returns=1)
            return ray.get(finished), pending

        yield from _stream(points, lambda point: remote.remote(point, weights), wait,
                           2 * max(1, int(ray.cluster_resources().get("CPU", 1))))
    finally:
        if started:  # leave a Ray instance this sweep joined
            ray.shutdown()


def _read_log(path: pathlib.Path, points: list[Point]) -> dict[int, dict]:
    """The complete records of the log by point index, rewriting it to them (a
    line cut short by a kill is dropped: its point flies again).

    Raises:
      SweepError: a record belongs to another spec or papilio version.
    """
    records: dict[int, dict] = {}
    kept = []
    text = path.read_text() if path.exists() else ""
    for line in text.splitlines(keepends=True):
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            break
        if not line.endswith("\n"):
            break
        index = record.get("index") if isinstance(record, dict) else None
        if not (_is_integer(index) and 0 <= index < len(points)) or index in records:
            raise SweepError(f"{path} holds a record of no point of this sweep: the sweep"
                             " folder is damaged")
        if record.get("papilio_version") != papilio.__version__:
            raise SweepError(f"{path} was written by papilio {record.get('papilio_version')},"
                             f" this is {papilio.__version__}: resume it with that version")
        if record.get("point") != json.loads(json.dumps(points[index].table)):
            raise SweepError(f"point {index} of {path} is not point {index} of its {SPEC}:"
                             " the spec was changed or the folder moved; start a new sweep")
        records[index] = record
        kept.append(line)
    runs.write_text(path, "".join(kept))
    return records


def run(spec: SweepSpec, out: pathlib.Path, weights: np.ndarray | None = None,
        executor: str = "local", processes: int = 0, address: str | None = None,
        progress: Callable[[int, int, dict], None] | None = None,
        stop_after: int | None = None) -> dict | None:
    """Run a new sweep into the folder out (which must be new or empty).

    Args:
      spec: the sweep (load_spec).
      weights: the weights of network(spec) for every point; None flies
        experiment 1 (feathering 0).
      executor: 'local' (worker processes) or 'ray' (one task per point).
      processes: worker processes of the local executor; 0 for one per CPU.
      address: the Ray cluster to join ('auto', 'ray://host:10001', ...);
        None starts a local Ray instance or uses this process's.
      progress: called as progress(points_done, points, record) after each point.
      stop_after: stop (as a kill would) once this many points are logged in
        this call; None runs to the end.

    Returns:
      The summary (summary.json), or None when stopped by stop_after.
    """
    out = pathlib.Path(out)
    _check_executor(executor)
    with runs.locked(out):
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise SweepError(f"output folder {out} already exists: choose another --out, or"
                             f" continue it with papilio sweep --resume {out}")
        points = spec.points(out)
        out.mkdir(parents=True, exist_ok=True)
        runs.write_text(out / SPEC, spec.source)
        if weights is not None:
            runs.write_json(out / runs.WEIGHTS,
                            {"weights": np.asarray(weights, dtype=float).tolist(),
                             "controller": spec.base.get("controller", {})})
        runs.write_text(out / LOG, "")
        return _sweep(spec, out, points, {}, weights, executor, processes, address, progress,
                      stop_after)


def network(spec: SweepSpec) -> controllers.ControllerParams:
    """The controller every point flies given weights with: the spec's
    [base.controller] (the paper's 4-4-1 without one)."""
    try:
        return config.controller_from_dict(spec.base.get("controller", {}))
    except config.ConfigError as error:
        raise SweepError(f"[base.controller]: {error}") from None


def resume(out: pathlib.Path, executor: str = "local", processes: int = 0,
           address: str | None = None, progress: Callable[[int, int, dict], None] | None = None,
           stop_after: int | None = None) -> dict | None:
    """Continue the sweep in folder out with its own spec (and network): the
    points its log holds are kept, the others flown. Arguments as for run."""
    out = pathlib.Path(out)
    _check_executor(executor)
    with runs.locked(out):
        if not (out / SPEC).is_file():
            raise SweepError(f"{out} has no {SPEC}: it is not a sweep folder")
        spec = load_spec(out / SPEC)
        weights = None
        if (out / runs.WEIGHTS).exists():
            weights = optimization.load_weights(out)
        points = spec.points(out)
        done = _read_log(out / LOG, points)
        return _sweep(spec, out, points, done, weights, executor, processes, address, progress,
                      stop_after)


def _check_executor(executor: str) -> None:
    if executor not in EXECUTORS:
        raise SweepError(f"unknown executor {executor!r}; choose one of: {', '.join(EXECUTORS)}")
    if executor == "ray" and importlib.util.find_spec("ray") is None:
        raise SweepError("the ray executor needs Ray: pip install 'papilio[ray]'")


def _sweep(spec: SweepSpec, out: pathlib.Path, points: list[Point], done: dict[int, dict],
           weights: np.ndarray | None, executor: str, processes: int, address: str | None,
           progress: Callable[[int, int, dict], None] | None, stop_after: int | None
           ) -> dict | None:
    """Fly the points not yet done, logging each as it comes back; once every
    point is done, write results.csv, timing.csv, sweep.png and summary.json.
    Returns the summary, or None when stopped before the end."""
    todo = [point for point in points if point.index not in done]
    processes = max(1, min(processes or len(os.sched_getaffinity(0)), len(todo)))
    start = time.perf_counter()
    flown = 0
    if todo and stop_after != 0:
        results = (_fly_local(todo, weights, processes) if executor == "local"
                   else _fly_ray(todo, weights, address))
        try:
            with open(out / LOG, "a") as log:
                for record in results:
                    line = json.dumps(record)
                    log.write(line + "\n")
                    log.flush()
                    os.fsync(log.fileno())
                    done[record["index"]] = json.loads(line)  # as a resumed sweep reads it
                    flown += 1
                    if progress:
                        progress(len(done), len(points), record)
                    if flown == stop_after:
                        break
        finally:
            results.close()  # the workers stop; points not back are flown on resume
    if len(done) < len(points):
        return None
    wall = time.perf_counter() - start
    records = [done[index] for index in range(len(points))]
    _write_results(out / RESULTS, spec, records)
    runs.write_text(out / TIMING, "index,wall_s\n" + "".join(
        f"{r['index']},{r['wall_s']!r}\n" for r in records))
    metric = np.array([r.get(spec.metric, math.nan) for r in records], dtype=float)
    with runs.atomic_path(out / PLOT, suffix=".png") as path:
        plots.sweep([axis.key for axis in spec.axes], [tuple(r["values"]) for r in records],
                    metric, spec.metric, path)
    errors = sum(r["status"] == "error" for r in records)
    summary = {
        "points": len(points), "ok": len(points) - errors, "errors": errors,
        "mode": spec.mode, "axes": [axis.key for axis in spec.axes], "metric": spec.metric,
        "experiment": "flapping_only" if weights is None else (
            "feathering_network" if network(spec).kind == "paper" else "mlp_controller"),
        "points_now": flown, "wall_s": wall, "points_per_s": flown / wall if flown else None,
        "executor": executor, "processes": processes if executor == "local" else None,
        "papilio_version": papilio.__version__, "mujoco_version": mujoco.__version__,
    }
    runs.write_json(out / SUMMARY, summary)
    return summary


def columns(spec: SweepSpec) -> list[str]:
    """The columns of results.csv."""
    return ["index", *(axis.key for axis in spec.axes), "status", "error", "terminated",
            "failure", *METRICS, "config"]


def _cell(value: Any) -> str:
    """A value as results.csv writes it: floats exactly (repr), lists and tables as JSON."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def _write_results(path: pathlib.Path, spec: SweepSpec, records: list[dict]) -> None:
    """results.csv: one row per point in order; the config column holds the full
    config of a point that flew and the overrides of one whose config was refused."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns(spec))
    for r in records:
        writer.writerow([_cell(v) for v in (
            r["index"], *r["values"], r["status"], r["error"], r.get("terminated"),
            r.get("failure"), *(r.get(m) for m in METRICS), r.get("config", r["point"]))])
    runs.write_text(path, text.getvalue())
