"""Why the optimised butterfly of experiment 2 cruises at 5.6 m/s under eq. 1.

A tow test: the body is held at the pitch it cruises at (its mean over the best
flight's last 5 s) in a stream of speed U (the plugin's wind), its wings driven
by the flapping curve and feathered by the optimised network (fed that pitch,
altitude 0 and the wing's own angle and state, every 1 ms as in flight), and
the aerodynamic force is averaged over the last of three wingbeats. Under
eq. 1 a panel moving edge-on feels nothing, so only the body's windward faces
hold back the wings' thrust; under the quasisteady model the same wings, edge-on
to the stream, feel C_D(0) = 0.39 on their whole area. The speed at which the
mean forward force crosses zero is each model's cruise speed for this network.

    .venv/bin/papilio optimize --out runs/paper          # experiment 2 (10-20 min)
    .venv/bin/python studies/eq1_speed.py runs/paper --plot docs/figures/eq1_tow.png
"""

import argparse
import dataclasses
import math
import pathlib

import mujoco
import numpy as np

from papilio.config import schema as config
from papilio.control import controllers, signals
from papilio.experiments import optimization
from papilio.physics import aero, flapping, model
from papilio.runs import folders as runs


def tow(run_config: config.RunConfig, weights: np.ndarray, pitch_rad: float, speed_m_s: float,
        force_model: str, wingbeats: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Mean aerodynamic force over the last wingbeat, wings and body apart, N,
    world frame: ((3,) wings, (3,) body)."""
    params = dataclasses.replace(run_config.aero, model=force_model,
                                 wind_m_s=(-speed_m_s, 0.0, 0.0))
    butterfly = model.build(run_config.butterfly, params, run_config.servo,
                            timestep_s=run_config.flight.dt_s)
    spec = butterfly.spec.copy()
    spec.delete(spec.joint("root"))  # the body held
    spec.body(model.BODY).quat = [math.cos(pitch_rad / 2), 0.0, -math.sin(pitch_rad / 2), 0.0]
    held = spec.compile()
    data = mujoco.MjData(held)
    curve = flapping.FlappingCurve.from_params(run_config.flapping)
    network = controllers.NeuralFeathering(weights, butterfly.butterfly.feather_range_rad)
    dt = held.opt.timestep
    control_steps = round(run_config.flight.control_dt_s / dt)
    nstep = round(wingbeats * curve.period_s / dt)
    last = round(curve.period_s / dt)
    flap_qpos = [held.joint(j).qposadr[0] for j in model.FLAP_JOINTS]
    flap_dof = [held.joint(j).dofadr[0] for j in model.FLAP_JOINTS]
    flap_ctrl = [held.actuator(j).id for j in model.FLAP_JOINTS]
    feather_ctrl = [held.actuator(j).id for j in model.FEATHER_JOINTS]
    data.qpos[flap_qpos] = curve.angle(0.0)
    data.qvel[flap_dof] = curve.rate(0.0)
    low, high = butterfly.butterfly.feather_range_rad
    body = held.body(model.BODY).id
    wings, hull = np.zeros(3), np.zeros(3)
    for step in range(nstep):
        time = step * dt
        if step % control_steps == 0:
            observation = signals.Observation(
                time_s=time, flight=np.arange(1), pitch_rad=np.array([pitch_rad]),
                altitude_m=np.zeros(1), flap_rad=data.qpos[flap_qpos[:1]].copy(),
                flap_state=np.array([curve.state(time)], dtype=float))
            data.ctrl[feather_ctrl] = np.clip(network(observation)[0], low, high)
        data.ctrl[flap_ctrl] = butterfly.servo.feedforward(
            curve.angle(time), curve.rate(time), curve.acceleration(time))
        mujoco.mj_step(held, data)
        if step >= nstep - last:
            panels = aero.panel_forces(held, data)
            on_body = panels.body == body
            hull += panels.force[on_body].sum(axis=0)
            wings += panels.force[~on_body].sum(axis=0)
    return wings / last, hull / last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=pathlib.Path, help="an experiment 2 run folder")
    parser.add_argument("--plot", type=pathlib.Path, help="PNG of the forces against U")
    args = parser.parse_args()
    run_config = config.load(args.run / runs.CONFIG)
    weights = optimization.load_weights(args.run)
    trajectory = np.load(args.run / runs.TRAJECTORY)
    time, pitch = trajectory["time_s"], trajectory["pitch_rad"]
    cruise = (time >= time[-1] - 5.0) & np.isfinite(pitch)
    pitch_rad = float(pitch[cruise].mean())
    speeds = np.arange(0.0, 8.01, 1.0)
    print(f"body held at the cruise's mean pitch {math.degrees(pitch_rad):.1f} deg;"
          " mean forces over a wingbeat, mN (x forward, z up)")
    print("U m/s | eq1 wings x, z | eq1 body x | quasisteady wings x, z | quasisteady body x")
    results = {name: [] for name in aero.MODELS}
    for speed in speeds:
        row = [f"{speed:4.1f}"]
        for name in aero.MODELS:
            wings, hull = tow(run_config, weights, pitch_rad, speed, name)
            results[name].append((wings, hull))
            row.append(f"{wings[0] * 1e3:+7.3f}, {wings[2] * 1e3:+7.3f} | {hull[0] * 1e3:+7.3f}")
        print(" | ".join(row))
    for name in aero.MODELS:
        net = np.array([w[0] + h[0] for w, h in results[name]])
        crossing = np.flatnonzero(np.diff(np.sign(net)) < 0)
        if len(crossing):
            i = crossing[0]
            speed = speeds[i] - net[i] * (speeds[i + 1] - speeds[i]) / (net[i + 1] - net[i])
            print(f"{name}: the mean forward force crosses zero at U = {speed:.2f} m/s")
        else:
            print(f"{name}: the mean forward force does not cross zero in 0 ... 8 m/s")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        figure, axes = plt.subplots(figsize=(7, 4.2))
        for name, colour in zip(aero.MODELS, ("tab:blue", "tab:orange")):
            wings = np.array([w for w, _ in results[name]]) * 1e3
            hull = np.array([h for _, h in results[name]]) * 1e3
            axes.plot(speeds, wings[:, 0] + hull[:, 0], "o-", color=colour,
                      label=f"{name}: forward force, wings + body")
            axes.plot(speeds, hull[:, 0], "--", color=colour, label=f"{name}: body alone")
        axes.axhline(0, color="0.5", lw=0.8)
        axes.set_xlabel("stream speed U (the body held at its cruise pitch) [m/s]")
        axes.set_ylabel("mean forward force over a wingbeat [mN]")
        axes.set_title("Experiment 2's best network, towed")
        axes.grid(alpha=0.3)
        axes.legend(fontsize=8)
        figure.tight_layout()
        figure.savefig(args.plot, dpi=120)


if __name__ == "__main__":
    main()
