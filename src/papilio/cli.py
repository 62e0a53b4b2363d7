"""The ``papilio`` command: parses arguments and calls the library."""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
import tempfile

from papilio import (aero, config, experiments, flapping, model, morphology, runs, simulation,
                     stability)

_ERRORS = (config.ConfigError, runs.RunFolderError, morphology.MorphologyError,
           flapping.FlappingError, aero.AeroError, model.ModelError, simulation.SimulationError)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text}")
    return value


def _threads(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError("must be >= 0 (0: one per CPU)")
    return value


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=pathlib.Path,
                        help="TOML run configuration (see a run folder's config.toml)")
    parser.add_argument("--preset", choices=sorted(morphology.PRESETS),
                        help="butterfly preset (default: ooe2009, or the config's)")
    parser.add_argument("--duration", type=_positive, metavar="S",
                        help="flight time, s (default 10)")
    parser.add_argument("--dt", type=_positive, metavar="S",
                        help="physics time step, s (default 1/1.2e4 = 8.33e-5)")


def _run_config(args: argparse.Namespace) -> config.RunConfig:
    overrides: dict = {}
    if args.preset:
        overrides["preset"] = args.preset
    flight = {}
    if args.duration is not None:
        flight["duration_s"] = args.duration
    if args.dt is not None:
        flight["dt_s"] = args.dt
    if flight:
        overrides["flight"] = flight
    base = config.load(args.config) if args.config else None
    return config.from_dict(overrides, base)


class _ProgressBar:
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


def _fly(args: argparse.Namespace) -> int:
    run_config = _run_config(args)
    progress = None if args.quiet else _ProgressBar()
    try:
        summary = experiments.fly(run_config, args.out, nthread=args.threads,
                                  overwrite=args.overwrite, progress=progress)
    finally:
        if progress:
            progress.close()
    print(f"{args.out}: {summary['terminated']} after {summary['sim_time_s']:.3f} s simulated"
          f" ({summary['wall_s']:.2f} s wall); final x {summary['final_x_m']:+.3f} m,"
          f" z {summary['final_z_m']:+.3f} m, pitch {summary['final_pitch_deg']:+.1f} deg")
    return 0


def _model(args: argparse.Namespace) -> int:
    run_config = _run_config(args)
    butterfly, _ = experiments.build(run_config)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=out.parent, prefix=f".{out.name}.",
                                     delete=False) as file:
        file.write(butterfly.to_xml())
    os.replace(file.name, out)
    m = butterfly.model
    print(f"{out}: {m.nbody - 1} bodies, {m.njnt} joints, {m.nu} servos, aerodynamics"
          f" {aero.PLUGIN_NAME}; open it with: python -m mujoco.viewer --mjcf {out}")
    return 0


def _stability(args: argparse.Namespace) -> int:
    run_config = _run_config(args)
    curve = flapping.FlappingCurve.from_params(run_config.flapping)
    for label, butterfly in (("paper model", run_config.butterfly),
                             (f"scaled x{args.scale:g} in size",
                              stability.scaled(run_config.butterfly, args.scale))):
        result = stability.bounds(butterfly, run_config.aero, run_config.servo, curve,
                                  body_speed_m_s=args.body_speed)
        print(f"{label}:")
        for bound in result:
            print(f"  dt < {bound.dt_max_s:10.3e} s  {bound.what}  at {bound.speed}")
        tight = stability.binding(result)
        print(f"  binding: dt < {tight.dt_max_s:.3e} s ({tight.what});"
              f" the run uses dt = {run_config.flight.dt_s:.3e} s")
    return 0


def parser() -> argparse.ArgumentParser:
    main_parser = argparse.ArgumentParser(
        prog="papilio", description="Physics-based butterfly flight (Ooe et al.'s model).")
    commands = main_parser.add_subparsers(dest="command", required=True)

    fly = commands.add_parser("fly", help="experiment 1: a flapping-only flight")
    _add_config_options(fly)
    fly.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/fly"),
                     help="run folder to write (default runs/fly)")
    fly.add_argument("--threads", type=_threads, default=1,
                     help="simulation threads, 0 for one per CPU (results do not depend on it)")
    fly.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    fly.add_argument("--quiet", action="store_true", help="no progress bar")
    fly.set_defaults(run=_fly)

    mjcf = commands.add_parser("model", help="write the butterfly as MJCF")
    _add_config_options(mjcf)
    mjcf.add_argument("--out", type=pathlib.Path, default=pathlib.Path("butterfly.xml"),
                      help="MJCF file to write (default butterfly.xml)")
    mjcf.set_defaults(run=_model)

    stab = commands.add_parser("stability", help="eq. 4 time-step bounds of the model")
    _add_config_options(stab)
    stab.add_argument("--body-speed", type=_positive, default=1.0, metavar="M_PER_S",
                      help="expected body speed, m/s (default 1)")
    stab.add_argument("--scale", type=_positive, default=100.0,
                      help="size factor of the scaled model (default 100)")
    stab.set_defaults(run=_stability)
    return main_parser


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except _ERRORS as error:
        print(f"papilio: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("papilio: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
