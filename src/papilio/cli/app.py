"""The `papilio` command's parser and entry point: one subcommand per verb, and each
error of the library as one line with exit status 2."""

from __future__ import annotations

import argparse
import sys

from papilio import engine_log
from papilio.cli import flights, outputs, training
from papilio.compiled import drive
from papilio.config import presets
from papilio.config import schema as config
from papilio.control import controllers, optimizers
from papilio.experiments import executors, optimization, sweep_spec, validation
from papilio.flight import course, trajectory, wingbeats
from papilio.flight.params import SimulationError
from papilio.outputs import gltf, video, viewer
from papilio.physics import aero, flapping, looks, model, morphology, wind
from papilio.runs import folders as runs
from papilio.runs import replay
from papilio.tasks import fitness
from papilio.tasks import registry as tasks

ERRORS = (config.ConfigError, presets.PresetError, runs.RunFolderError,
          morphology.MorphologyError, flapping.FlappingError, aero.AeroError, wind.WindError,
          model.ModelError, SimulationError, controllers.ControllerError,
          optimization.OptimizationError, optimizers.OptimizerError, drive.DriveError,
          executors.ExecutorError, replay.ReplayError, video.VideoError, viewer.ViewerError,
          gltf.GltfError, trajectory.TrajectoryError, wingbeats.WingbeatError,
          sweep_spec.SweepError, tasks.TaskError, fitness.FitnessError, course.CourseError,
          validation.ValidationError, looks.LookError, OSError)
"""The errors that reach the user as one message (their text says what to do)."""


def parser() -> argparse.ArgumentParser:
    main_parser = argparse.ArgumentParser(
        prog="papilio", description="Physics-based butterfly flight (Ooe et al.'s model).")
    commands = main_parser.add_subparsers(dest="command", required=True)
    flights.add_fly(commands)
    training.add_optimize(commands)
    training.add_sweep(commands)
    outputs.add_render(commands)
    outputs.add_export(commands)
    outputs.add_view(commands)
    flights.add_model(commands)
    flights.add_stability(commands)
    flights.add_validate(commands)
    return main_parser


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    engine_log.quiet()  # MuJoCo's warnings go to a run's mujoco.log, never to stdout
    try:
        return args.run(args)
    except ERRORS as error:
        print(f"papilio: error: {' '.join(str(error).splitlines())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("papilio: interrupted; nothing was written", file=sys.stderr)
        return 130
