"""Speed of one flight: papilio against a naive Python loop, in one process.

papilio: the compiled papilio.aero plugin inside MuJoCo's step, the physics
steps run by mujoco.batch.Batch.rollout on one thread.
naive: the same model without the plugin; each step, Python computes eq. 1 on
every panel with numpy (papilio.physics.aero_reference), writes the generalized force
into qfrc_applied and steps with mj_step1/mj_step2.

Both fly the paper's flapping-only flight at the paper's dt, with the altitude
band switched off so that both run every step. The same flight under the
plugin's quasisteady model (aero.model), with and without its rotational
force, and eq. 1's in moving air (a 1 - cos gust, 64 modes of turbulence and a
shear: papilio.physics.wind), are timed beside eq. 1's, all alternating, for the cost
of a step of each. Run:

    .venv/bin/python benchmarks/flight_speed.py [--duration 10] [--repeat 3]
"""

import argparse
import dataclasses
import json
import os
import platform
import time

import mujoco
import numpy as np

from papilio.flight.flights import Flights
from papilio.flight.params import FlightParams
from papilio.physics import aero, aero_reference, flapping, model, wind


AERO = {
    "eq1": aero.AeroParams(),
    "quasisteady": aero.AeroParams(model="quasisteady"),
    "quasisteady_rotational": aero.AeroParams(model="quasisteady", rotational=True),
    "eq1_moving_air": aero.AeroParams(
        gust=wind.GustParams(kind="1-cos", velocity_m_s=(0.0, 0.5, 0.0)),
        turbulence=wind.TurbulenceParams(sigma_m_s=0.2),
        shear=wind.ShearParams(velocity_m_s=(1.0, 0.0, 0.0))),
}
"""The aerodynamics timed side by side."""


def papilio_flight(params: FlightParams, aero_params: aero.AeroParams = AERO["eq1"]
                   ) -> tuple[float, np.ndarray]:
    butterfly = model.build(aero_params=aero_params, timestep_s=params.dt_s)
    curve = flapping.FlappingCurve.from_params(flapping.FlappingParams())
    flights = Flights(butterfly, curve, params, nthread=1)
    start = time.perf_counter()
    record = flights.run(1)
    return time.perf_counter() - start, record.final_com_m[0]


def naive_flight(params: FlightParams) -> tuple[float, np.ndarray]:
    with_air = model.build(timestep_s=params.dt_s)
    vacuum = model.build(timestep_s=params.dt_s, with_plugin=False)
    curve = flapping.FlappingCurve.from_params(flapping.FlappingParams())
    flights = Flights(with_air, curve, params, nthread=1)  # for the start state
    m, data = vacuum.model, mujoco.MjData(vacuum.model)
    table = aero_reference.panel_table(m, bodies=[m.body(name).id for name in
                                                  (model.BODY, *model.WINGS)])
    a = vacuum.aero
    data.qpos[:] = flights.initial_qpos()
    data.qvel[:] = flights.initial_qvel()
    mujoco.mj_forward(m, data)
    com0 = data.xipos[1].copy()
    nstep = params.nstep
    t = np.arange(nstep) * params.dt_s
    command = vacuum.servo.feedforward(curve.angle(t), curve.rate(t), curve.acceleration(t))
    start = time.perf_counter()
    for step in range(nstep):
        data.ctrl[vacuum.flap_ctrl] = command[step]
        mujoco.mj_step1(m, data)
        forces = aero_reference.forces(m, data, table, a.rho_kg_m3, a.cd, a.wind_m_s)
        data.qfrc_applied[:] = forces.qfrc
        mujoco.mj_step2(m, data)
    wall = time.perf_counter() - start
    mujoco.mj_kinematics(m, data)
    return wall, data.xipos[1] - com0


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as file:
            for line in file:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="flight time, s")
    parser.add_argument("--repeat", type=int, default=3, help="papilio runs (best is kept)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()

    params = dataclasses.replace(FlightParams(), duration_s=args.duration,
                                 altitude_limit_m=1e9)
    runs = {name: [] for name in AERO}
    for _ in range(args.repeat):  # alternating, so that all see the same machine
        for name, results in runs.items():
            results.append(papilio_flight(params, AERO[name]))
    papilio_wall, papilio_com = min(runs["eq1"], key=lambda run: run[0])
    quasisteady_wall = min(wall for wall, _ in runs["quasisteady"])
    rotational_wall = min(wall for wall, _ in runs["quasisteady_rotational"])
    moving_air_wall = min(wall for wall, _ in runs["eq1_moving_air"])
    naive_wall, naive_com = naive_flight(params)
    steps = params.nstep
    figures = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{cpu_name()}, {os.cpu_count()} CPUs",
        "mujoco": mujoco.__version__,
        "flight_s": args.duration,
        "steps": steps,
        "papilio_wall_s": papilio_wall,
        "papilio_us_per_step": papilio_wall / steps * 1e6,
        "naive_wall_s": naive_wall,
        "naive_us_per_step": naive_wall / steps * 1e6,
        "speedup": naive_wall / papilio_wall,
        "quasisteady_wall_s": quasisteady_wall,
        "quasisteady_us_per_step": quasisteady_wall / steps * 1e6,
        "quasisteady_over_eq1": quasisteady_wall / papilio_wall,
        "quasisteady_rotational_wall_s": rotational_wall,
        "quasisteady_rotational_over_eq1": rotational_wall / papilio_wall,
        "moving_air_wall_s": moving_air_wall,
        "moving_air_over_eq1": moving_air_wall / papilio_wall,
        "final_com_difference_m": float(np.linalg.norm(papilio_com - naive_com)),
    }
    print(f"{args.duration:g} s flight, {steps} steps of {params.dt_s:.4g} s, one thread")
    print(f"  papilio (plugin + Batch.rollout): {papilio_wall:8.3f} s"
          f"  ({figures['papilio_us_per_step']:.2f} us/step, best of {args.repeat})")
    print(f"  naive (numpy panels in a Python loop): {naive_wall:8.3f} s"
          f"  ({figures['naive_us_per_step']:.2f} us/step)")
    print(f"  speed-up: {figures['speedup']:.1f}x; the paper: about 66 s")
    print(f"  papilio with aero.model = quasisteady: {quasisteady_wall:8.3f} s"
          f"  ({figures['quasisteady_us_per_step']:.2f} us/step,"
          f" {figures['quasisteady_over_eq1']:.2f}x eq. 1's step)")
    print(f"  ... with its rotational force: {rotational_wall:8.3f} s"
          f"  ({figures['quasisteady_rotational_over_eq1']:.2f}x eq. 1's step)")
    print(f"  eq. 1 in moving air (gust, 64-mode turbulence, shear): {moving_air_wall:8.3f} s"
          f"  ({figures['moving_air_over_eq1']:.2f}x eq. 1's step)")
    print(f"  final centre of mass, papilio vs naive: {figures['final_com_difference_m']:.2e} m"
          " apart (the same forces to 1e-12; a tumbling flight amplifies round-off)")
    if args.json:
        with open(args.json, "w") as file:
            json.dump(figures, file, indent=2)


if __name__ == "__main__":
    main()
