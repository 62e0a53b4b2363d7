"""Options that several commands share, and the run config they give."""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

from papilio import files
from papilio.config import fast, presets
from papilio.config import schema as config
from papilio.control import networks
from papilio.experiments import optimization
from papilio.flight import course
from papilio.runs import folders as runs
from papilio.tasks import registry as tasks


def positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text}")
    return value


def within(low: float, high: float):
    """An argparse type: a number in [low, high]."""
    def number(text: str) -> float:
        value = positive(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be a number in [{low:g}, {high:g}], got"
                                             f" {text}")
        return value
    return number


def count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError("must be an integer >= 0")
    return value


def port(text: str) -> int:
    value = count(text)
    if value > 65535:
        raise argparse.ArgumentTypeError("must be a port number, 0 to 65535")
    return value


def add_config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=pathlib.Path,
                        help="TOML run configuration (see a run folder's config.toml); with"
                             " --weights, keys on top of the weights' own config (the keys it"
                             " does not give keep theirs)")
    parser.add_argument("--set", action="append", default=[], dest="settings",
                        metavar="SECTION.KEY=VALUE",
                        help="one key on top of the config, repeatable, later ones winning:"
                             " a TOML value (4, true, [0.0, 0.5, 0.0]; a plain word is a"
                             " string), e.g. --set flight.duration_s=4 --set gust.kind=1-cos")
    parser.add_argument("--preset", choices=presets.names(),
                        help="preset (default: ooe2009, the paper's, or the config's)")
    parser.add_argument("--duration", type=positive, metavar="S",
                        help="flight time, s (default 10)")
    parser.add_argument("--dt", type=positive, metavar="S",
                        help="physics time step, s (default 1/1.2e4 = 8.33e-5)")


def add_task_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", metavar="|".join(tasks.NAMES),
                        help="what the flight is for (papilio.tasks.registry): its fitness, termination"
                             " and observations; a config with the paper's network gets the"
                             " task's mlp")
    parser.add_argument("--targets", type=pathlib.Path, metavar="FILE",
                        help="the waypoints task's course: a CSV of x, y, z rows (m, relative"
                             " to the start)")


def add_fast_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fast", action="store_true",
                        help=f"fast mode: dt {fast.FAST_DT_S:.3g} s ({fast.FAST_MULTIPLE}x the"
                             f" paper's) with {fast.FAST_SERVO_RAD_S:g} rad/s servos and, for"
                             " optimize, the compiled drive; its errors stay within the bounds of"
                             " papilio.config.fast (docs/guides/fast-mode.md)")


def run_config_of(args: argparse.Namespace) -> config.RunConfig:
    """The config the options give: the base (--config, or with --weights the weights'
    own config; else the preset's defaults), then on top of it, in order, the --config
    that goes on top of --weights, each --set, and --duration, --dt and --record-dt."""
    overlay = getattr(args, "overlay", None)
    if args.preset and args.config and overlay is None:
        raise config.ConfigError(
            "--preset and --config (or --weights, which brings its run's config) do not mix:"
            " a config file names its own preset (preset = \"...\")")
    if args.config:
        run_config = config.load(args.config)
    else:
        run_config = config.from_dict({"preset": args.preset} if args.preset else {})
    layers = []
    if overlay is not None:
        layers.append((f"--config {overlay}", config.read_table(overlay)))
    for setting in getattr(args, "settings", []):
        layers.append((f"--set {setting}", config.assignment(setting)))
    flight = {}
    if args.duration is not None:
        flight["duration_s"] = args.duration
    if args.dt is not None:
        flight["dt_s"] = args.dt
    if getattr(args, "record_dt", None) is not None:
        flight["record_dt_s"] = args.record_dt
    if flight:
        layers.append((" and ".join(f"--{option}" for option, given in (
            ("duration", args.duration), ("dt", args.dt),
            ("record-dt", getattr(args, "record_dt", None))) if given is not None),
            {"flight": flight}))
    trained = run_config
    for what, table in layers:
        run_config = config.overlay(table, run_config, what)
    task, targets = getattr(args, "task", None), getattr(args, "targets", None)
    if targets is not None and (task or run_config.task.name) != "waypoints":
        raise tasks.TaskError("--targets gives the waypoints task's course: add --task waypoints")
    if getattr(args, "weights", None):  # the base is the weights' own config
        tasks.check_weights(trained, task or run_config.task.name)
    if task is not None or targets is not None:
        run_config = tasks.apply(run_config, task or run_config.task.name,
                                 course.load(targets) if targets is not None else None)
    if getattr(args, "fast", False):
        if args.dt is not None:
            raise config.ConfigError(f"--fast sets the time step ({fast.FAST_DT_S:.4g} s):"
                                     " give --fast or --dt, not both")
        run_config = fast.apply(run_config)
    return run_config


def warn_of_fast_mode_limits(args: argparse.Namespace, run_config: config.RunConfig) -> None:
    """Where --fast runs a controller that reshapes the stroke without a rate limit."""
    if getattr(args, "fast", False) and fast.unlimited_stroke(run_config):
        print("papilio: warning: the controller reshapes the stroke with no rate limit, and"
              " the fast mode's error bounds do not hold for that (docs/guides/fast-mode.md):"
              " set [flight] stroke_amplitude_rate_per_s and stroke_offset_rate_deg_s,"
              " e.g. 10 and 400", file=sys.stderr)


class ProgressBar:
    """A tqdm bar of physics steps, fed by Flights.run's progress callback."""

    def __init__(self) -> None:
        self._bar = None

    def __call__(self, done: int, total: int) -> None:
        if self._bar is None:
            from tqdm import tqdm
            self._bar = tqdm(total=total, unit="step", unit_scale=True, desc="flight",
                             file=sys.stderr)
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def weights_config(args: argparse.Namespace) -> None:
    """With --weights: resolve it (a run folder or a shipped network) and take the
    config the weights were trained with as the base, a --config going on top of it
    (run_config_of); where the folder holds no config, a --config is the whole one."""
    if args.weights:
        args.weights = networks.resolve(args.weights)  # a run folder or a shipped network
        optimization.load_weights(args.weights)  # a readable file, before its config
        trained = args.weights / runs.CONFIG
        if args.config is None or files.exists(trained):  # else --config is the whole one
            args.overlay, args.config = args.config, trained
        if args.preset and args.config == trained:  # allowed where it is the weights' own
            preset = config.load(args.config).preset
            if args.preset != preset:
                raise config.ConfigError(
                    f"--weights {args.weights} was trained with preset {preset!r}, not"
                    f" --preset {args.preset!r}: drop --preset, or give --preset {preset}")
            args.preset = None
