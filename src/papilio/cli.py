"""The ``papilio`` command: parses arguments and calls the library."""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

from papilio.compiled import drive
from papilio.config import schema as config, fast, presets
from papilio.config import factory
from papilio.control import controllers, networks, optimizers
from papilio.experiments import evaluation, fly as experiments, optimization, sweep
from papilio.flight import course, trajectory
from papilio.flight.params import SimulationError
from papilio.outputs import gltf, video, viewer
from papilio.physics import aero, flapping, model, morphology, stability
from papilio.runs import replay, folders as runs
from papilio.tasks import fitness, registry as tasks

_ERRORS = (config.ConfigError, runs.RunFolderError, morphology.MorphologyError,
           flapping.FlappingError, aero.AeroError, model.ModelError, SimulationError,
           optimization.OptimizationError, optimizers.OptimizerError, drive.DriveError,
           evaluation.ExecutorError, replay.ReplayError, video.VideoError, viewer.ViewerError,
           gltf.GltfError, trajectory.TrajectoryError, sweep.SweepError, tasks.TaskError,
           course.CourseError, OSError)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError("must be an integer >= 0")
    return value


def _port(text: str) -> int:
    value = _count(text)
    if value > 65535:
        raise argparse.ArgumentTypeError("must be a port number, 0 to 65535")
    return value


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=pathlib.Path,
                        help="TOML run configuration (see a run folder's config.toml)")
    parser.add_argument("--preset", choices=presets.names(),
                        help="preset (default: ooe2009, the paper's, or the config's)")
    parser.add_argument("--duration", type=_positive, metavar="S",
                        help="flight time, s (default 10)")
    parser.add_argument("--dt", type=_positive, metavar="S",
                        help="physics time step, s (default 1/1.2e4 = 8.33e-5)")


def _add_task_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", metavar="|".join(tasks.NAMES),
                        help="what the flight is for (papilio.tasks.registry): its fitness, termination"
                             " and observations; a config with the paper's network gets the"
                             " task's mlp")
    parser.add_argument("--targets", type=pathlib.Path, metavar="FILE",
                        help="the waypoints task's course: a CSV of x, y, z rows (m, relative"
                             " to the start)")


def _add_fast_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fast", action="store_true",
                        help=f"fast mode: dt {fast.FAST_DT_S:.3g} s ({fast.FAST_MULTIPLE}x the"
                             f" paper's) with {fast.FAST_SERVO_RAD_S:g} rad/s servos and, for"
                             " optimize, the compiled drive; its errors stay within the bounds of"
                             " papilio.config.fast (README, 'Fast mode')")


def _run_config(args: argparse.Namespace) -> config.RunConfig:
    overrides: dict = {}
    if args.preset and args.config:
        raise config.ConfigError(
            "--preset and --config (or --weights, which brings its run's config) do not mix:"
            " a config file names its own preset (preset = \"...\")")
    if args.preset:
        overrides["preset"] = args.preset
    flight = {}
    if args.duration is not None:
        flight["duration_s"] = args.duration
    if args.dt is not None:
        flight["dt_s"] = args.dt
    if getattr(args, "record_dt", None) is not None:
        flight["record_dt_s"] = args.record_dt
    if flight:
        overrides["flight"] = flight
    base = config.load(args.config) if args.config else None
    run_config = config.from_dict(overrides, base)
    task, targets = getattr(args, "task", None), getattr(args, "targets", None)
    if targets is not None and (task or run_config.task.name) != "waypoints":
        raise tasks.TaskError("--targets gives the waypoints task's course: add --task waypoints")
    if getattr(args, "weights", None) and task is not None:
        tasks.check_weights(run_config, task)  # the config is the weights' own
    if task is not None or targets is not None:
        run_config = tasks.apply(run_config, task or run_config.task.name,
                                 course.load(targets) if targets is not None else None)
    if getattr(args, "fast", False):
        if args.dt is not None:
            raise config.ConfigError(f"--fast sets the time step ({fast.FAST_DT_S:.4g} s):"
                                     " give --fast or --dt, not both")
        run_config = fast.apply(run_config)
    return run_config


def _warn_of_fast_mode_limits(args: argparse.Namespace, run_config: config.RunConfig) -> None:
    """Where --fast runs a controller that reshapes the stroke without a rate limit."""
    if getattr(args, "fast", False) and fast.unlimited_stroke(run_config):
        print("papilio: warning: the controller reshapes the stroke with no rate limit, and"
              " the fast mode's error bounds do not hold for that (README, 'Fast mode'):"
              " set [flight] stroke_amplitude_rate_per_s and stroke_offset_rate_deg_s,"
              " e.g. 10 and 400", file=sys.stderr)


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


def _weights_config(args: argparse.Namespace) -> None:
    """With --weights: resolve it (a run folder or a shipped network) and, without
    --config, take the config the weights were trained with."""
    if args.weights:
        args.weights = networks.resolve(args.weights)  # a run folder or a shipped network
        optimization.load_weights(args.weights)  # a readable file, before its config
        if not args.config:  # fly the model the weights were found for
            args.config = args.weights / runs.CONFIG
            if args.preset:  # allowed where it is the weights' own
                trained = config.load(args.config).preset
                if args.preset != trained:
                    raise config.ConfigError(
                        f"--weights {args.weights} was trained with preset {trained!r}, not"
                        f" --preset {args.preset!r}: drop --preset, or give --preset {trained}")
                args.preset = None


def _fly(args: argparse.Namespace) -> int:
    weights = None
    _weights_config(args)
    run_config = _run_config(args)
    _warn_of_fast_mode_limits(args, run_config)
    if args.weights:
        weights = optimization.load_weights(args.weights, run_config.controller)
    progress = None if args.quiet else _ProgressBar()
    try:
        summary = experiments.fly(run_config, args.out, nthread=args.threads,
                                  overwrite=args.overwrite, progress=progress, weights=weights)
    finally:
        if progress:
            progress.close()
    print(f"{args.out}: {summary['terminated']} after {summary['sim_time_s']:.3f} s simulated"
          f" ({summary['wall_s']:.2f} s wall); final x {summary['final_x_m']:+.3f} m,"
          f" z {summary['final_z_m']:+.3f} m, pitch {summary['final_pitch_deg']:+.1f} deg")
    return 0


def _optimize(args: argparse.Namespace) -> int:
    if args.resume:
        given = (args.seed, args.particles, args.iterations, args.optimizer, args.fitness,
                 args.controller)
        if (args.config or args.preset or args.duration or args.dt or args.start or args.fast
                or args.task or args.targets or any(value is not None for value in given)):
            raise config.ConfigError("--resume continues a run with its own config.toml:"
                                     " give no other settings")
        run_config = config.load(args.resume / runs.CONFIG)
        out = args.resume
    else:
        run_config = _run_config(args)
        changes = {key: value for key, value in (
            ("optimizer", args.optimizer), ("seed", args.seed), ("fitness", args.fitness))
            if value is not None}
        search = {key: value for key, value in (
            ("particles", args.particles), ("iterations", args.iterations)) if value is not None}
        network = {} if args.controller is None else {"kind": args.controller}
        run_config = config.from_dict({"optimize": changes, "search": search,
                                       "controller": network}, run_config)
        _warn_of_fast_mode_limits(args, run_config)
        out = args.out
    start = None
    if args.start:  # the weights of a run folder or shipped network, for this network
        start = optimization.load_weights(networks.resolve(args.start), run_config.controller)
    executor = evaluation.make(args.executor, nthread=args.threads, address=args.address)
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(total=run_config.search.iterations, unit="gen", desc="optimize",
                   file=sys.stderr)

    def progress(generation: int, total: int, record: dict) -> None:
        if bar is not None:
            fitness = [f for f in record["fitness"] if math.isfinite(f)]
            mean = sum(fitness) / len(fitness) if fitness else float("nan")
            bar.set_postfix(best=f"{record['best_fitness']:.4g}", mean=f"{mean:.4g}")
            bar.n = generation
            bar.refresh()

    try:
        summary = optimization.optimize(run_config, out, resume=bool(args.resume),
                                        executor=executor, progress=progress, start=start)
    except KeyboardInterrupt:
        print(f"papilio: interrupted; continue with: papilio optimize --resume {out}",
              file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
        executor.close()
    print(f"{out}: best H {summary['initial_best_H']:.4g} (generation 1) ->"
          f" {summary['final_best_H']:.4g} after {summary['generations']} generations;"
          f" best flight {summary['best_sim_time_s']:.2f} s, {summary['best_terminated']},"
          f" forward speed {summary['best_forward_speed_mps']:+.3f} m/s"
          f" ({summary['wall_s']:.0f} s wall)")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    options = {"executor": args.executor, "processes": args.processes, "address": args.address}
    if args.resume:
        if args.spec or args.out or args.weights:
            raise sweep.SweepError("--resume continues a sweep with its own sweep.toml (and"
                                   " network): give no SPEC, --out or --weights")
        out = args.resume
    elif args.spec is None:
        raise sweep.SweepError("give a sweep spec (TOML), or --resume DIR")
    else:
        spec = sweep.load_spec(args.spec)
        weights = (optimization.load_weights(args.weights, sweep.network(spec))
                   if args.weights else None)
        out = args.out or pathlib.Path("runs/sweep")
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(unit="point", desc="sweep", file=sys.stderr)
    errors = 0

    def progress(done: int, total: int, record: dict) -> None:
        nonlocal errors
        errors += record["status"] == "error"
        if bar is not None:
            bar.total = total
            bar.n = done
            bar.set_postfix(errors=errors)

    try:
        if args.resume:
            summary = sweep.resume(out, progress=progress, **options)
        else:
            summary = sweep.run(spec, out, weights=weights, progress=progress, **options)
    except KeyboardInterrupt:
        print(f"papilio: interrupted; continue with: papilio sweep --resume {out}",
              file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    rate = summary["points_per_s"]
    print(f"{out}: {summary['points']} points ({summary['ok']} flew, {summary['errors']} with"
          f" an invalid config), {summary['points_now']} of them run now in"
          f" {summary['wall_s']:.1f} s" + (f" ({rate:.2f} points/s)" if rate else "")
          + f"; {sweep.RESULTS}, {sweep.PLOT} of {summary['metric']}")
    return 0


def _render(args: argparse.Namespace) -> int:
    out = args.out or args.run_dirs[0] / "flight.mp4"
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(unit="frame", desc="render", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        result = video.render_mp4(args.run_dirs, out, width=args.width, height=args.height,
                                  fps=args.fps, slowmo=args.slowmo, trail=not args.no_trail,
                                  camera=args.camera,
                                  progress=progress if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    print(f"{out}: {result['frames']} frames, {result['video_s']:.2f} s of video of"
          f" {result['duration_s']:.2f} s of flight ({result['frames'] / result['render_s']:.0f}"
          f" frames/s), {args.camera} camera: wingspan {result['wingspan_share']:.0%} of the"
          " width")
    return 0


def _export(args: argparse.Namespace) -> int:
    out = args.out or args.run_dirs[0] / "flight.glb"
    gltf.export_glb(args.run_dirs, out, fps=args.fps)
    print(f"{out}: animated glTF 2.0 binary ({out.stat().st_size / 1e6:.2f} MB), Y-up, metres")
    return 0


def _view(args: argparse.Namespace) -> int:
    server = viewer.serve(args.run_dirs, port=args.port)
    url = viewer.address(server)
    print(f"papilio viewer of {len(args.run_dirs)} flight(s) at {url} (Ctrl-C to stop)",
          flush=True)
    if args.open:
        import webbrowser
        webbrowser.open(url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


def _model(args: argparse.Namespace) -> int:
    _weights_config(args)
    run_config = _run_config(args)
    weights = (optimization.load_weights(args.weights, run_config.controller)
               if args.weights else None)
    butterfly, curve = factory.build(run_config)
    what = "no drive (set ctrl yourself)"
    if not args.no_drive:
        butterfly = drive.standalone(butterfly, curve, run_config, weights)
        what = (f"{drive.PLUGIN_NAME} with the {run_config.controller.describe()} network"
                if weights is not None else f"{drive.PLUGIN_NAME}, flapping only")
    out = pathlib.Path(args.out)
    runs.write_text(out, butterfly.to_xml())
    m = butterfly.model
    rigid = int((m.body_mass > 0).sum())
    print(f"{out}: {rigid} rigid bodies, {m.njnt} joints, {m.nu} servos, aerodynamics"
          f" {aero.PLUGIN_NAME}, {what}; open it with: python -m mujoco.viewer --mjcf {out}"
          " (and load keyframe 'start')")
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
    fly.add_argument("--threads", type=_count, default=1,
                     help="simulation threads, 0 for one per CPU (results do not depend on it)")
    fly.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    fly.add_argument("--record-dt", type=_positive, metavar="S",
                     help="sample interval of trajectory.npz, s, a multiple of the time step"
                          " (default 1e-3; the time step records every step)")
    fly.add_argument("--quiet", action="store_true", help="no progress bar")
    fly.add_argument("--weights", type=pathlib.Path, metavar="RUN_DIR",
                     help="let the network of an optimize run folder set the feathering"
                          " (an mlp's also the flapping; its config.toml unless --config is"
                          " given), or a network shipped with papilio by name:"
                          f" {', '.join(networks.names()) or 'none'}")
    _add_task_options(fly)
    _add_fast_option(fly)
    fly.set_defaults(run=_fly)

    opt = commands.add_parser("optimize", help="experiment 2: the feathering network by PSO")
    _add_config_options(opt)
    _add_task_options(opt)
    _add_fast_option(opt)
    opt.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/optimize"),
                     help="run folder to write (default runs/optimize)")
    opt.add_argument("--resume", type=pathlib.Path, metavar="RUN_DIR",
                     help="continue an interrupted run from its checkpoint")
    opt.add_argument("--start", type=pathlib.Path, metavar="RUN_DIR",
                     help="centre the first generation on the best weights of a run folder"
                          " (or a shipped network) of the same network, e.g. to refine it"
                          " under another fitness or flight setting")
    opt.add_argument("--optimizer", choices=sorted(optimizers.OPTIMIZERS),
                     help="pso (the paper's, default) or cmaes")
    opt.add_argument("--fitness", choices=fitness.FITNESSES,
                     help="eq. 5 as printed (literal, default), with (1 - |y|) x (corrected),"
                          " or cruise (level flight at [cruise] target_speed_m_s)")
    opt.add_argument("--controller", choices=controllers.KINDS,
                     help="the paper's 4-4-1 feathering network (paper, default) or the"
                          " [controller] mlp, which also modulates the flapping")
    opt.add_argument("--seed", type=_count, help="random seed (default 0)")
    opt.add_argument("--particles", type=_count, help="swarm size (default 20)")
    opt.add_argument("--iterations", type=_count, help="generations (default 100)")
    opt.add_argument("--executor", choices=evaluation.EXECUTORS, default="local",
                     help="local (one Batch over this machine's cores) or ray")
    opt.add_argument("--address", help="Ray cluster address, with --executor ray")
    opt.add_argument("--threads", type=_count, default=0,
                     help="Batch threads of the local executor (default 0: one per CPU)")
    opt.add_argument("--quiet", action="store_true", help="no progress bar")
    opt.set_defaults(run=_optimize)

    sweeps = commands.add_parser("sweep", help="one flight per point of a grid or random"
                                 " sweep over config keys")
    sweeps.add_argument("spec", type=pathlib.Path, nargs="?", metavar="SPEC",
                        help="sweep spec (TOML): [sweep] mode, [base] overrides, [axes]")
    sweeps.add_argument("--out", type=pathlib.Path,
                        help="sweep folder to write (default runs/sweep)")
    sweeps.add_argument("--resume", type=pathlib.Path, metavar="DIR",
                        help="continue an interrupted sweep: fly the points its log lacks")
    sweeps.add_argument("--executor", choices=sweep.EXECUTORS, default="local",
                        help="local (worker processes) or ray (one task per point)")
    sweeps.add_argument("--address", help="Ray cluster address, with --executor ray")
    sweeps.add_argument("--processes", type=_count, default=0,
                        help="worker processes of the local executor (default 0: one per CPU)")
    sweeps.add_argument("--weights", type=pathlib.Path, metavar="RUN_DIR",
                        help="let the network of an optimize run folder set the feathering"
                             " (default: feathering 0, experiment 1)")
    sweeps.add_argument("--quiet", action="store_true", help="no progress bar")
    sweeps.set_defaults(run=_sweep)

    render = commands.add_parser("render", help="an MP4 of one or more flights")
    render.add_argument("run_dirs", type=pathlib.Path, nargs="+", metavar="RUN_DIR",
                        help="run folders of papilio fly or optimize, shown together")
    render.add_argument("--out", type=pathlib.Path,
                        help="MP4 to write (default: RUN_DIR/flight.mp4 of the first)")
    render.add_argument("--width", type=int, default=640, help="pixels (default 640)")
    render.add_argument("--height", type=int, default=480, help="pixels (default 480)")
    render.add_argument("--fps", type=_positive, default=30.0, help="frames/s (default 30)")
    render.add_argument("--slowmo", type=_positive, default=1.0,
                        help="times slower than real time (default 1: real time)")
    render.add_argument("--no-trail", action="store_true", help="do not draw the track")
    render.add_argument("--camera", default="follow", metavar="|".join(video.CAMERAS),
                        help="follow: close, the wingspan 40%% of the width (default);"
                             " wide: every whole track in one view")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.set_defaults(run=_render)

    export = commands.add_parser("export", help="an animated glTF (.glb) of flights")
    export.add_argument("run_dirs", type=pathlib.Path, nargs="+", metavar="RUN_DIR")
    export.add_argument("--format", choices=("glb",), default="glb", help="glb (glTF 2.0)")
    export.add_argument("--out", type=pathlib.Path,
                        help=".glb to write (default: RUN_DIR/flight.glb of the first)")
    export.add_argument("--fps", type=_positive, default=60.0,
                        help="animation samples per second (default 60)")
    export.set_defaults(run=_export)

    view = commands.add_parser("view", help="play flights in a local web page")
    view.add_argument("run_dirs", type=pathlib.Path, nargs="+", metavar="RUN_DIR")
    view.add_argument("--port", type=_port, default=8000,
                      help="port on 127.0.0.1 (default 8000; 0: any free one)")
    view.add_argument("--open", action="store_true", help="open the page in a browser")
    view.set_defaults(run=_view)

    mjcf = commands.add_parser("model", help="write the butterfly as MJCF")
    _add_config_options(mjcf)
    mjcf.add_argument("--out", type=pathlib.Path, default=pathlib.Path("butterfly.xml"),
                      help="MJCF file to write (default butterfly.xml)")
    mjcf.add_argument("--weights", type=pathlib.Path, metavar="RUN_DIR",
                      help="fly the network of an optimize run folder (or a shipped network:"
                           f" {', '.join(networks.names()) or 'none'}) in the model's"
                           f" {drive.PLUGIN_NAME} plugin; its config comes with it")
    mjcf.add_argument("--no-drive", action="store_true",
                      help=f"leave out {drive.PLUGIN_NAME}: the servos hold ctrl as the host"
                           " sets it")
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
