"""How far the compiled and the Python paths' flights of one network drift apart.

Both paths compute the same flight: the same model, the same formulas, the
same start. They do not compute it in the same order of operations (the
network's sums, the feathering's ramp, the quaternions of the inputs), so
they agree to rounding at the start. This study flies a run's network once on
each path (the compiled one as a standalone model stepped by mj_step, the
Python one through Flights.run), and once more on the Python path with its start
velocity nudged by 1e-15 m/s, and prints when the distance between the body
positions first reaches each power of ten: compiled against Python, and Python
against its nudged self. Where the two columns grow alike, the paths part
because the flight grows any rounding, not because they compute it differently.

    .venv/bin/python studies/path_divergence.py [RUN_DIR] [--duration S] [--fast]
        [--course SEED INDEX] [--json F]

RUN_DIR defaults to the shipped cruise network (papilio fly --weights cruise). For a
waypoints network, --course flies course INDEX of the random courses that SEED draws
(papilio.flight.course.draws, as studies/tasks/unseen.py) instead of the run's own,
and the study also prints the points each path passes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import mujoco
import numpy as np

from papilio.compiled import drive
from papilio.config import factory, fast as fast_mode
from papilio.config import schema as config
from papilio.experiments import optimization
from papilio.flight import course
from papilio.control import networks
from papilio.runs import folders as runs


def fly(run_dir: pathlib.Path, duration_s: float, fast: bool,
        drawn: tuple[int, int] | None = None) -> dict:
    run_config = config.load(run_dir / runs.CONFIG)
    run_config = dataclasses.replace(run_config, flight=dataclasses.replace(
        run_config.flight, duration_s=duration_s))
    if drawn is not None:
        seed, index = drawn
        points = course.draws(seed, index + 1, len(run_config.task.targets_m),
                              run_config.task.course_shape)[index]
        run_config = dataclasses.replace(run_config, task=dataclasses.replace(
            run_config.task, targets_m=tuple(tuple(map(float, p)) for p in points)))
    if fast:
        run_config = fast_mode.apply(run_config)
    weights = optimization.load_weights(run_dir, run_config.controller)
    butterfly, curve = factory.build(run_config)
    record = factory.flights_of(run_config, butterfly, curve).run(
        1, factory.controller_of(run_config, weights))
    python_qpos = record.qpos[0]
    # the Python path again, its start velocity along x one rounding step (1e-15 m/s) off
    nudged_velocity = np.array(run_config.flight.initial_velocity_m_s, dtype=float)[None]
    nudged_velocity[0, 0] += 1e-15
    nudged = factory.flights_of(run_config, butterfly, curve).run(
        1, factory.controller_of(run_config, weights), start_velocity_m_s=nudged_velocity)
    every = int(round(run_config.flight.record_dt_s / run_config.flight.dt_s))

    standalone = drive.standalone(butterfly, curve, run_config, weights).model
    data = mujoco.MjData(standalone)
    mujoco.mj_resetDataKeyframe(standalone, data, standalone.key(drive.START_KEY).id)
    compiled_qpos = np.full_like(python_qpos, np.nan)
    state = drive.state_slice(standalone)
    for step in range(every * (len(python_qpos) - 1) + 1):
        if step % every == 0:
            compiled_qpos[step // every] = data.qpos
        if data.plugin_state[state][drive.STATUS]:
            break  # the flight ended (papilio.drive's status)
        mujoco.mj_step(standalone, data)
    ntarget = len(run_config.task.targets_m) if run_config.task.flies_course else 0
    end = drive.read_state(data.plugin_state[state][None], len(weights), ntarget)
    nudged_qpos = nudged.qpos[0]
    lived = (np.isfinite(python_qpos[:, 0]) & np.isfinite(compiled_qpos[:, 0])
             & np.isfinite(nudged_qpos[:, 0]))
    time_s = record.time_s[lived]
    gap_m = np.linalg.norm(python_qpos[lived, :3] - compiled_qpos[lived, :3], axis=1)
    nudged_gap_m = np.linalg.norm(python_qpos[lived, :3] - nudged_qpos[lived, :3], axis=1)
    first, nudged_first = {}, {}
    for power in range(-16, 0):
        for gaps, times in ((gap_m, first), (nudged_gap_m, nudged_first)):
            reached = np.flatnonzero(gaps >= 10.0**power)
            if len(reached):
                times[f"1e{power}"] = float(time_s[reached[0]])
    passed = {}
    if ntarget:
        passed = {"python": int(np.isfinite(record.course_reached_s[0]).sum()),
                  "compiled": int(np.isfinite(end.course_reached_s[0]).sum()),
                  "python_reached_s": record.course_reached_s[0].tolist(),
                  "compiled_reached_s": end.course_reached_s[0].tolist()}
    return {"run": str(run_dir), "fast": fast, "dt_s": run_config.flight.dt_s,
            "course": drawn, "points_passed": passed,
            "duration_s": duration_s, "time_s": time_s[::10].tolist(),
            "gap_m": gap_m[::10].tolist(), "first_time_s": first,
            "final_gap_m": float(gap_m[-1]), "nudged_gap_m": nudged_gap_m[::10].tolist(),
            "nudged_first_time_s": nudged_first, "nudged_final_gap_m": float(nudged_gap_m[-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=pathlib.Path, nargs="?")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--fast", action="store_true")
    parser.add_argument("--course", type=int, nargs=2, metavar=("SEED", "INDEX"))
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    run_dir = args.run or networks.resolve("cruise")
    result = fly(run_dir, args.duration, args.fast, args.course)
    print(f"{run_dir}: first time the body positions are this far apart (s)")
    print("gap (m)  compiled vs Python  Python vs Python nudged")
    for power in range(-16, 0):
        gap = f"1e{power}"
        times = [result[key].get(gap) for key in ("first_time_s", "nudged_first_time_s")]
        if any(time is not None for time in times):
            print(f"{gap:>7}  " + "  ".join("-" if time is None else f"{time:18.4f}"
                                            for time in times))
    print(f"at the end: {result['final_gap_m']:.3g} m and {result['nudged_final_gap_m']:.3g} m")
    if result["points_passed"]:
        print(f"points passed: {result['points_passed']}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
