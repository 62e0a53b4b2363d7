"""Where a step's work goes: MuJoCo's bare step against papilio's, under Linux perf.

For each of compiled_speed.step_models' three models of the paper's butterfly (bare,
bare + papilio.aero, the compiled butterfly), a child process runs --blocks rollouts
of 2 400 steps under `perf record`, and its samples are counted by library and by
function. MuJoCo's composite rigid body pass, factorisation and solve of the
inertia (mj_crb, mj_factorI, mj_solveLD) do the same work in all three models (the
same tree), so their samples scale each model's others: every part is given in per
cent of the bare step's work, and a model's total as its work against the bare
step's.

This counts work, not time. It leaves out what the plugin's memory traffic costs
MuJoCo's own functions, which slow alike with the scale above; compiled_speed.py's
interleaved blocks measure time. Samples outside the stepping (the child's start-up,
its model compile) are left out as far as their functions say so: Python's, numpy's
BLAS threads' and MuJoCo's C++ compiler's.

Needs Linux perf (Debian: linux-perf) and permission to sample one's own
processes (kernel.perf_event_paranoid at most 2).

Run:

    .venv/bin/python benchmarks/step_profile.py [--fast] [--blocks 300] [--json FILE]
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

MODELS = ("bare", "bare_aero", "compiled")
SCALE = ("mj_crb", "mj_factorI", "mj_solveLD")
"""MuJoCo functions whose work is the same in the three models."""
FREQUENCY_HZ = 10_000
"""perf's sampling rate."""


class ProfileError(RuntimeError):
    """perf is missing or could not sample."""


def child(name: str, blocks: int, fast_mode: bool) -> None:
    """Step one model through mujoco.rollout for blocks blocks (run under perf)."""
    import mujoco
    from mujoco import rollout

    from compiled_speed import BLOCK_STEPS, step_models, worst_case
    from papilio.config import schema as config, fast
    from papilio.physics import engine_timer

    run_config = worst_case(fast.apply(config.from_dict({})) if fast_mode
                            else config.from_dict({}))
    weights = np.random.default_rng(0).uniform(-1, 1, 25)
    m, state, control = step_models(run_config, weights)[name]
    control = None if control is None else control[:, :BLOCK_STEPS]
    with engine_timer.off():
        for _ in range(blocks):
            rollout.rollout(m, mujoco.MjData(m), state[None], control, nstep=BLOCK_STEPS)


def in_step(library: str, function: str) -> bool:
    """Whether a sample's function belongs to the stepping rather than start-up."""
    if library.startswith(("libpython", "python")) or "openblas" in library or "::" in function:
        return False
    return not function.startswith(("mjC", "mjX", "_Py", "Py"))


def samples(data_path: str) -> dict[tuple[str, str], int]:
    """perf report's sample counts by (library, function)."""
    text = subprocess.run(
        ["perf", "report", "-i", data_path, "--no-children", "-n", "--sort", "dso,sym",
         "--stdio", "-t", ";"], check=True, capture_output=True, text=True).stdout
    counts: dict[tuple[str, str], int] = {}
    for line in text.splitlines():
        fields = [field.strip() for field in line.split(";")]
        if line.startswith("#") or len(fields) < 4 or not fields[1].isdigit():
            continue
        library, function = fields[2], fields[3].removeprefix("[.] ").removeprefix("[k] ")
        if in_step(library, function):
            key = (library, function)
            counts[key] = counts.get(key, 0) + int(fields[1])
    return counts


def profile(blocks: int, fast_mode: bool) -> dict[str, dict]:
    """Per model: its work against the bare step's, and its parts' per cent of it."""
    here = os.path.dirname(os.path.abspath(__file__))
    counts = {}
    with tempfile.TemporaryDirectory() as folder:
        for name in MODELS:
            data_path = os.path.join(folder, f"{name}.data")
            command = [sys.executable, os.path.join(here, "step_profile.py"), "--child", name,
                       "--blocks", str(blocks)] + (["--fast"] if fast_mode else [])
            # numpy's BLAS threads would spin beside the rollouts: one thread
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
            run = subprocess.run(["perf", "record", "-q", "-F", str(FREQUENCY_HZ), "-o",
                                  data_path, "--", *command], capture_output=True, text=True,
                                 env=env)
            if run.returncode != 0:
                raise ProfileError(f"perf record of the {name} model failed"
                                   f" ({run.returncode}): {run.stderr.strip()[-2000:]}")
            counts[name] = samples(data_path)

    def scale_of(name: str) -> float:
        return sum(n for (_, function), n in counts[name].items() if function in SCALE)

    bare_total = sum(counts["bare"].values())
    out = {}
    for name in MODELS:
        factor = scale_of("bare") / scale_of(name)
        by_library: dict[str, float] = {}
        for (library, _), n in counts[name].items():
            by_library[library] = by_library.get(library, 0.0) + n * factor / bare_total * 100
        extra = {}
        for key in set(counts[name]) | set(counts["bare"]):
            share = (counts[name].get(key, 0) * factor - counts["bare"].get(key, 0))
            extra[f"{key[0]}: {key[1]}"] = share / bare_total * 100
        out[name] = {"work_ratio": sum(counts[name].values()) * factor / bare_total,
                     "percent_by_library": dict(sorted(by_library.items(),
                                                       key=lambda item: -item[1])),
                     "percent_added_by_function": dict(sorted(
                         ((k, v) for k, v in extra.items() if abs(v) >= 0.1),
                         key=lambda item: -item[1]))}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fast", action="store_true", help="the fast mode's models")
    parser.add_argument("--blocks", type=int, default=300,
                        help="rollouts of 2 400 steps per model (default 300)")
    parser.add_argument("--json")
    parser.add_argument("--child", choices=MODELS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.blocks < 1:
        parser.error(f"--blocks must be at least 1, got {args.blocks}")
    if args.child:
        child(args.child, args.blocks, args.fast)
        return
    try:
        if shutil.which("perf") is None:
            raise ProfileError("step_profile.py needs Linux perf on the PATH"
                               " (Debian: apt install linux-perf)")
        figures = profile(args.blocks, args.fast)
    except ProfileError as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    for name, row in figures.items():
        print(f"{name}: {row['work_ratio']:.3f}x the bare step's work")
        if name == "bare":
            continue
        bare = figures["bare"]["percent_by_library"]
        for library, share in row["percent_by_library"].items():
            added = share - bare.get(library, 0.0)
            if abs(added) >= 0.1:
                print(f"  {added:+6.2f} %  {library} (all of it)")
        for part, share in list(row["percent_added_by_function"].items())[:12]:
            print(f"  {share:+6.2f} %  {part}")
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"date": time.strftime("%Y-%m-%d"), "fast": args.fast,
                       "blocks": args.blocks, "profile": figures}, file, indent=2)


if __name__ == "__main__":
    main()
