"""How far from the paper's time step a flight can go: errors against dt.

Each setting (time step dt, servo natural frequency wn, integrator, wing panel
rings) is flown and compared with the reference, the paper's dt with
papilio's default servos, Euler and panels, on four measures:

  force    the wingbeat-averaged aerodynamic force with the body held (its
           mass and inertia 1e6 times larger, gravity off), over wingbeats
           2 and 3, as a fraction of the weight: |F - F_ref| / W;
  track    the largest distance of the body's centre of mass from the
           reference's over the first 0.1 s and 0.3 s of the flapping-only
           flight, mm (the flight is unstable, so longer horizons measure
           its chaos, not the step's error);
  vacuum   the whole butterfly's mean vertical acceleration in vacuum less
           free fall, as a fraction of g (studies/vacuum_bias.py);
  fitness  H of a fixed network over its whole flight against the
           reference's (the shipped cruise network, 10 s, compiled path).

The reference of each setting has the same servos at a quarter of the
paper's dt (Euler): the rows measure the step's error, the paper's dt's
included; a softer servo is a change of the model, not an error of the step.

The corrected settings add the fast mode's two corrections of the step
(papilio.config.fast: the air on the midpoint pose, the momentum hold); their
reference stays the uncorrected one, and the held-body force is measured
without the hold (a held body is not free, and the hold's force is no force of
the air); --corrected flies only those, putting their rows in place of a JSON
file's corrected ones.

The butterfly is the preset's (default swallowtail, whose cruise network
serves the fitness). Prints a table, and writes it as JSON and a figure:

    .venv/bin/python studies/convergence.py --preset ooe2009 \
        --json docs/figures/convergence_ooe2009.json --plot docs/figures/convergence.png
    .venv/bin/python studies/convergence.py --replot docs/figures/convergence_ooe2009.json \
        --plot docs/figures/convergence.png
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import time

import mujoco
import numpy as np

from papilio.compiled import drive
from papilio.config import schema as config, fast
from papilio.config import factory
from papilio.control import controllers, networks
from papilio.flight import analysis
from papilio.flight.flights import Flights
from papilio.flight.record import DISCARD
from papilio.physics import model
from papilio.tasks import fitness

PAPER_DT_S = fitness.PAPER_DT_S
INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "RK4": mujoco.mjtIntegrator.mjINT_RK4}


REFERENCE_DT_S = PAPER_DT_S / 4
"""The reference's time step, s: a quarter of the paper's, so that the paper's
own error shows (a first-order method's error at dt/4 is a quarter of it at dt)."""


@dataclasses.dataclass(frozen=True)
class Setting:
    dt_s: float = PAPER_DT_S
    servo_rad_s: float = 1.0e4
    integrator: str = "Euler"
    wing_rings: int | None = None  # None: the preset's
    corrected: bool = False  # the fast mode's corrections of the step (papilio.config.fast)

    def label(self) -> str:
        rings = "" if self.wing_rings is None else f", {self.wing_rings} rings"
        corrected = ", corrected" if self.corrected else ""
        return (f"dt {self.dt_s:.3g} s ({self.dt_s / PAPER_DT_S:.0f}x), wn {self.servo_rad_s:g},"
                f" {self.integrator}{rings}{corrected}")


def run_config(preset: str, setting: Setting, **flight) -> config.RunConfig:
    table = {"preset": preset,
             "servo": {"natural_frequency_rad_s": setting.servo_rad_s},
             "flight": {"dt_s": setting.dt_s, **flight}}
    if setting.wing_rings is not None:
        table["butterfly"] = {"wing_rings": setting.wing_rings}
    rc = config.from_dict(table)
    if setting.corrected:
        rc = dataclasses.replace(rc, aero=fast.corrected(rc.aero))
    return rc


def _with_integrator(butterfly: model.ButterflyModel, name: str) -> model.ButterflyModel:
    spec = butterfly.spec.copy()
    spec.option.integrator = INTEGRATORS[name]
    return dataclasses.replace(butterfly, spec=spec, model=spec.compile())


def flights(rc: config.RunConfig, setting: Setting, vacuum: bool = False
            ) -> Flights:
    if vacuum:
        rc = dataclasses.replace(rc, aero=dataclasses.replace(rc.aero, rho_kg_m3=1e-12))
    butterfly, curve = factory.build(rc)
    butterfly = _with_integrator(butterfly, setting.integrator)
    return Flights(butterfly, curve, rc.flight, nthread=1)


def held_force(preset: str, setting: Setting, before_step=None, lead_steps: float = 0.0
               ) -> np.ndarray:
    """Mean aerodynamic force over wingbeats 2 and 3 with the body held at its
    start (its pose and velocity put back before every step), N: the free
    joint's share of qfrc_passive, which sums the plugin's force on every body.
    The momentum hold stays off: a held body is not free, and the hold's force
    is no force of the air.

    before_step(flights, data, step, t), if given, runs before each step once the
    body is put back (studies/held_force_kinematics.py sets the wings there);
    lead_steps leads the servo command by that many steps."""
    rc = run_config(preset, setting, duration_s=0.3, altitude_limit_m=1e9)
    rc = dataclasses.replace(rc, aero=dataclasses.replace(rc.aero, momentum=False))
    f = flights(rc, setting)
    m, data, b = f.butterfly.model, mujoco.MjData(f.butterfly.model), f.butterfly
    qpos0, qvel0 = f.initial_qpos(), f.initial_qvel()
    data.qpos[:], data.qvel[:] = qpos0, qvel0
    period = 1 / rc.flapping.frequency_hz
    nstep = round(3 * period / setting.dt_s)
    first = round(period / setting.dt_s)
    time = np.arange(nstep) * setting.dt_s
    lead = time + lead_steps * setting.dt_s
    command = b.servo.feedforward(f.curve.angle(lead), f.curve.rate(lead),
                                  f.curve.acceleration(lead))
    force = np.zeros(3)
    for step in range(nstep):
        data.qpos[:7], data.qvel[:6] = qpos0[:7], qvel0[:6]
        if before_step is not None:
            before_step(f, data, step, time[step])
        data.ctrl[b.flap_ctrl], data.ctrl[b.feather_ctrl] = command[step], 0.0
        mujoco.mj_step(m, data)
        if step >= first:
            force += data.qfrc_passive[:3]
        if not np.isfinite(data.qpos).all():
            return np.full(3, np.nan)
    return force / (nstep - first)


def track(preset: str, setting: Setting, duration_s: float = 0.3) -> np.ndarray:
    """Body centre of mass every 1 ms of the flapping-only flight, m."""
    record_dt = setting.dt_s * max(1, round(1e-3 / setting.dt_s))
    rc = run_config(preset, setting, duration_s=duration_s, record_dt_s=record_dt,
                    altitude_limit_m=1e9)
    with np.errstate(invalid="ignore", over="ignore"):
        return flights(rc, setting).run(1).com_m[0]


def vacuum_bias(preset: str, setting: Setting, duration_s: float = 0.3) -> float:
    """Mean vertical acceleration of the whole butterfly in vacuum, over g, plus 1."""
    record_dt = setting.dt_s * max(1, round(1e-3 / setting.dt_s))
    rc = run_config(preset, setting, duration_s=duration_s, record_dt_s=record_dt,
                    altitude_limit_m=1e9)
    f = flights(rc, setting, vacuum=True)
    with np.errstate(invalid="ignore", over="ignore"):
        qpos = f.run(1).qpos[0]
    return analysis.free_fall_departure(f.butterfly.model, qpos, record_dt)


def cruise_fitness(setting: Setting) -> tuple[float, float]:
    """H of the shipped cruise network flown 10 s at the setting, and the wall time, s
    (the compiled path; the Python path under RK4, which the drive refuses)."""
    folder = networks.resolve("cruise")
    weights = np.array(json.loads((folder / "best_weights.json").read_text())["weights"])
    base = config.load(folder / "config.toml")
    rc = dataclasses.replace(base, servo=dataclasses.replace(
        base.servo, natural_frequency_rad_s=setting.servo_rad_s),
        flight=dataclasses.replace(base.flight, dt_s=setting.dt_s))
    if setting.wing_rings is not None:
        rc = dataclasses.replace(rc, butterfly=dataclasses.replace(
            rc.butterfly, wing_rings=setting.wing_rings))
    if setting.corrected:
        rc = dataclasses.replace(rc, aero=fast.corrected(rc.aero))
    f = flights(rc, setting)
    score = fitness.make("cruise", rc.flight, rc.cruise, rc.butterfly.total_mass_kg)
    start = time.perf_counter()
    if setting.integrator == "RK4":
        network = controllers.make(rc.controller, weights,
                                   f.butterfly.butterfly.feather_range_rad)
        record = f.run(1, network, score=score, sink=DISCARD, power=True)
    else:
        record = drive.CompiledFlights(f, rc.controller, "cruise", rc.cruise, nthread=1).run(
            weights[None])
    return float(score.flight_fitness(record)[0]), time.perf_counter() - start


def default_settings() -> list[Setting]:
    """dt from the paper's to 1 ms under Euler and implicit, for servos of 1e4
    (papilio's default), 3000 and 1000 rad/s within their stability bound
    dt < 2 / wn; RK4; and the wing's panel rings from 1 to 8 at the paper's dt."""
    settings = []
    for wn in (1e4, 3e3, 1e3):
        for dt_factor in (1, 2, 3, 4, 6, 12):
            dt = PAPER_DT_S * dt_factor
            if dt * wn < 2:
                settings += [Setting(dt, wn, "Euler"), Setting(dt, wn, "implicit")]
    settings += [Setting(PAPER_DT_S, 1e3, "RK4"), Setting(PAPER_DT_S * 6, 1e3, "RK4")]
    settings += [Setting(PAPER_DT_S, 1e4, "Euler", wing_rings=rings) for rings in (1, 4, 8)]
    return settings + corrected_settings()


def corrected_settings() -> list[Setting]:
    """Euler with the fast mode's corrections: 3000 rad/s servos from the paper's
    dt to six times it, 1000 rad/s at six and twelve times (one step per 1 ms)."""
    return ([Setting(PAPER_DT_S * k, 3e3, "Euler", corrected=True) for k in (1, 2, 3, 4, 6)]
            + [Setting(PAPER_DT_S * k, 1e3, "Euler", corrected=True) for k in (6, 12)])


def study(preset: str, settings: list[Setting], progress=print) -> list[dict]:
    """Each setting's errors against REFERENCE_DT_S with the same servos (Euler,
    the preset's panels): the error of the step alone, not of a softer servo,
    which is a change of the model."""
    weight = (config.from_dict({"preset": preset}).butterfly.total_mass_kg
              * model.GRAVITY_M_S2)
    references = {}
    rows = []
    for setting in settings:
        if setting.servo_rad_s not in references:
            reference = Setting(dt_s=REFERENCE_DT_S, servo_rad_s=setting.servo_rad_s)
            references[setting.servo_rad_s] = (held_force(preset, reference),
                                               track(preset, reference),
                                               cruise_fitness(reference))
        ref_force, ref_track, (ref_h, ref_wall) = references[setting.servo_rad_s]
        row = {"dt_s": setting.dt_s, "servo_rad_s": setting.servo_rad_s,
               "integrator": setting.integrator, "wing_rings": setting.wing_rings,
               "corrected": setting.corrected}
        with np.errstate(invalid="ignore", over="ignore"):
            force = held_force(preset, setting)
            com = track(preset, setting)
            gap = np.linalg.norm(com - ref_track, axis=1)
            failed = np.flatnonzero(~np.isfinite(gap))
            row["fails_at_s"] = float(failed[0] * 1e-3) if len(failed) else None
            row["force_error_of_weight"] = float(np.linalg.norm(force - ref_force) / weight)
            row["track_error_mm_0.1s"] = float(np.max(gap[:101]) * 1e3)
            row["track_error_mm_0.3s"] = float(np.max(gap) * 1e3)
            row["vacuum_bias_of_g"] = float(vacuum_bias(preset, setting))
            h, wall = cruise_fitness(setting)
        row["cruise_H"], row["cruise_H_ratio"] = h, h / ref_h
        row["cruise_wall_s"], row["cruise_speedup"] = wall, ref_wall / wall
        rows.append(row)
        progress(f"{setting.label():52s} force {row['force_error_of_weight']:8.3%} of W,"
                 f" track {row['track_error_mm_0.1s']:7.3f} / {row['track_error_mm_0.3s']:7.2f}"
                 f" mm, vacuum {row['vacuum_bias_of_g']:+7.3%} g, cruise H"
                 f" {row['cruise_H_ratio']:6.3f} x ref, {wall:5.2f} s"
                 + (f", fails at {row['fails_at_s']:.3f} s" if row["fails_at_s"] is not None
                    else ""))
    return rows


def plot(rows: list[dict], path: pathlib.Path, preset: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8), constrained_layout=True)
    keys = [("force_error_of_weight", "held-body force error / weight", 100, "%"),
            ("track_error_mm_0.1s", "track error over 0.1 s", 1, "mm"),
            ("vacuum_bias_of_g", "|vacuum bias| / g", 100, "%"),
            ("cruise_H_ratio", "cruise H / reference", 1, "")]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        if row["wing_rings"] is None and row["fails_at_s"] is None:
            groups.setdefault((row["integrator"], row["servo_rad_s"],
                               row.get("corrected", False)), []).append(row)
    for ax, (key, title, scale, unit) in zip(axes, keys):
        for (integrator, wn, corrected), group in sorted(groups.items()):
            dts = [r["dt_s"] * 1e3 for r in group]
            values = [r[key] * scale for r in group]
            style = "^-" if corrected else "o-" if integrator == "Euler" else "s--"
            ax.plot(dts, np.abs(values) if key == "vacuum_bias_of_g" else values, style,
                    label=f"{integrator}, wn {wn:g}" + (", corrected" if corrected else ""))
        ax.set_xscale("log")
        ax.set_xlabel("time step, ms")
        ax.set_title(title + (f", {unit}" if unit else ""))
        ax.grid(alpha=0.3)
    for ax in axes[:3]:
        ax.set_yscale("log")
    # the fast mode's bounds (papilio.config.fast.BOUNDS)
    for ax, bound in zip(axes, (1.0, 1.0, 1.0)):
        ax.axhline(bound, color="k", lw=0.8, ls=":")
    axes[3].axhline(1.05, color="k", lw=0.8, ls=":")
    fig.suptitle(f"{preset} butterfly: errors against a quarter of the paper's step, same"
                 " servos (dotted: the fast mode's bounds)", fontsize=10)
    axes[3].axhline(0.95, color="k", lw=0.8, ls=":")
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="swallowtail")
    parser.add_argument("--json", type=pathlib.Path)
    parser.add_argument("--plot", type=pathlib.Path)
    parser.add_argument("--replot", type=pathlib.Path, metavar="JSON",
                        help="plot the rows of an earlier --json instead of flying")
    parser.add_argument("--corrected", action="store_true",
                        help="fly only the corrected settings; with --json, put their rows"
                             " in place of the file's corrected ones and keep the others")
    args = parser.parse_args()
    if args.replot:
        saved = json.loads(args.replot.read_text())
        plot(saved["rows"], args.plot, saved["preset"])
        return
    rows = study(args.preset, corrected_settings() if args.corrected else default_settings())
    if args.corrected and args.json and args.json.exists():
        saved = json.loads(args.json.read_text())
        rows = [row for row in saved["rows"] if not row.get("corrected", False)] + rows
    if args.json:
        args.json.write_text(json.dumps({"preset": args.preset, "rows": rows}, indent=1))
    if args.plot:
        plot(rows, args.plot, args.preset)


if __name__ == "__main__":
    main()
