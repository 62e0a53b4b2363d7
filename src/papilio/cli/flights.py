"""`papilio fly`, `papilio model` and `papilio stability`: one flight, the MJCF, the
time-step bounds."""

from __future__ import annotations

import argparse
import json
import pathlib

import mujoco

from papilio.cli import options
from papilio.compiled import drive
from papilio.config import factory
from papilio.control import networks
from papilio.experiments import fly as experiments, optimization, validation
from papilio.physics import aero, flapping, stability
from papilio.runs import folders as runs


def run_fly(args: argparse.Namespace) -> int:
    weights = None
    options.weights_config(args)
    run_config = options.run_config_of(args)
    options.warn_of_fast_mode_limits(args, run_config)
    if args.weights:
        weights = optimization.load_weights(args.weights, run_config.controller)
    progress = None if args.quiet else options.ProgressBar()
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


def run_model(args: argparse.Namespace) -> int:
    runs.check_file_destination(pathlib.Path(args.out), example="butterfly.xml")
    options.weights_config(args)
    run_config = options.run_config_of(args)
    weights = (optimization.load_weights(args.weights, run_config.controller)
               if args.weights else None)
    butterfly, curve = factory.build(run_config)
    what = "no drive (set ctrl yourself)"
    if not args.no_drive:
        butterfly = drive.standalone(butterfly, curve, run_config, weights)
        what = (f"{drive.PLUGIN_NAME} with the {run_config.controller.describe()} network"
                if weights is not None else f"{drive.PLUGIN_NAME}, flapping only")
        if mujoco.mj_name2id(butterfly.model, mujoco.mjtObj.mjOBJ_BODY, drive.TARGET_BODY) >= 0:
            what += (f", following the mocap body '{drive.TARGET_BODY}' (drag it: Ctrl and the"
                     " right mouse button)")
    out = pathlib.Path(args.out)
    for name, data in butterfly.assets.items():  # the texture the MJCF names, beside it
        runs.write_bytes(out.parent / name, data)
    runs.write_text(out, butterfly.to_xml())
    m = butterfly.model
    rigid = int((m.body_mass > 0).sum())
    print(f"{out}: {rigid} rigid bodies, {m.njnt} joints, {m.nu} servos, aerodynamics"
          f" {aero.PLUGIN_NAME}, {what}; open it with: python -m mujoco.viewer --mjcf {out}"
          " (and load keyframe 'start')")
    return 0


def run_stability(args: argparse.Namespace) -> int:
    run_config = options.run_config_of(args)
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


def add_fly(commands: "argparse._SubParsersAction") -> None:
    """The `papilio fly` subcommand."""
    fly = commands.add_parser("fly", help="experiment 1: a flapping-only flight")
    options.add_config_options(fly)
    fly.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/fly"),
                     help="run folder to write (default runs/fly)")
    fly.add_argument("--threads", type=options.count, default=1,
                     help="simulation threads, 0 for one per CPU (results do not depend on it)")
    fly.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    fly.add_argument("--record-dt", type=options.positive, metavar="S",
                     help="sample interval of trajectory.npz, s, a multiple of the time step"
                          " (default 1e-3; the time step records every step)")
    fly.add_argument("--quiet", action="store_true", help="no progress bar")
    fly.add_argument("--weights", type=pathlib.Path, metavar="RUN_DIR",
                     help="let the network of an optimize run folder set the feathering"
                          " (an mlp's also the flapping; its config.toml unless --config is"
                          " given), or a network shipped with papilio by name:"
                          f" {', '.join(networks.names()) or 'none'}")
    options.add_task_options(fly)
    options.add_fast_option(fly)
    fly.set_defaults(run=run_fly)



def run_validate(args: argparse.Namespace) -> int:
    if args.json:
        runs.check_file_destination(args.json, "--json", example="validation.json")
    run_dir = args.run_dir
    if run_dir is None:
        run_dir = args.out
        if not args.quiet:
            print(f"flying the shipped {validation.SHIPPED} network into {run_dir} (every step"
                  " recorded)")
        validation.fly_shipped(run_dir, overwrite=args.overwrite)
    results = validation.check(run_dir)
    for row in results:
        verdict = "pass" if row["passes"] else "FAIL"
        print(f"{verdict}  {row['quantity']:58s} {row['shown']:10.3f}   target"
              f" {row['target']}")
    passed = sum(row["passes"] for row in results)
    print(f"{run_dir}: {passed} of {len(results)} rows pass")
    if args.json:
        runs.write_text(args.json, json.dumps({"run": str(run_dir), "rows": results},
                                              indent=1) + "\n")
    return 0


def add_validate(commands: "argparse._SubParsersAction") -> None:
    """The `papilio validate` subcommand."""
    check = commands.add_parser(
        "validate", help="a flight's figures against measured butterflies, row by row")
    check.add_argument("run_dir", type=pathlib.Path, nargs="?", metavar="RUN_DIR",
                       help="a run folder of papilio fly (best recorded at every step:"
                            " --record-dt equal to the time step); default: fly the shipped"
                            f" {validation.SHIPPED} network into --out")
    check.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/validate"),
                       help="where the shipped network's flight goes (default runs/validate)")
    check.add_argument("--overwrite", action="store_true", help="replace that run folder")
    check.add_argument("--json", type=pathlib.Path, metavar="FILE",
                       help="also write the rows with their figures as JSON")
    check.add_argument("--quiet", action="store_true", help="no message before the flight")
    check.set_defaults(run=run_validate)


def add_model(commands: "argparse._SubParsersAction") -> None:
    """The `papilio model` subcommand."""
    mjcf = commands.add_parser("model", help="write the butterfly as MJCF")
    options.add_config_options(mjcf)
    mjcf.add_argument("--out", type=pathlib.Path, default=pathlib.Path("butterfly.xml"),
                      help="MJCF file to write (default butterfly.xml)")
    mjcf.add_argument("--weights", type=pathlib.Path, metavar="RUN_DIR",
                      help="fly the network of an optimize run folder (or a shipped network:"
                           f" {', '.join(networks.names()) or 'none'}) in the model's"
                           f" {drive.PLUGIN_NAME} plugin; its config comes with it")
    mjcf.add_argument("--no-drive", action="store_true",
                      help=f"leave out {drive.PLUGIN_NAME}: the servos hold ctrl as the host"
                           " sets it")
    mjcf.set_defaults(run=run_model)



def add_stability(commands: "argparse._SubParsersAction") -> None:
    """The `papilio stability` subcommand."""
    stab = commands.add_parser("stability", help="eq. 4 time-step bounds of the model")
    options.add_config_options(stab)
    stab.add_argument("--body-speed", type=options.within(1e-6, 1e3), default=1.0,
                      metavar="M_PER_S", help="expected body speed, m/s, up to 1000 (default 1)")
    stab.add_argument("--scale", type=options.within(1e-3, 1e3), default=100.0,
                      help="size factor of the scaled model, 0.001 to 1000 (default 100)")
    stab.set_defaults(run=run_stability)
