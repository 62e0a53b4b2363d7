"""The environments' ids, constants and checks: what an env step takes and gives.

``papilio/Cruise-v0`` (level flight at a target speed),
``papilio/Waypoints-v0`` (a course of 3-D points, a new random one at every
reset unless one is given) and ``papilio/Follow-v0`` (a moving target, on a new
random path at every reset) are registered with gymnasium 1.x when papilio.env
is imported (``gymnasium.make("papilio/Waypoints-v0")``), each with
``max_episode_steps`` of its default flight time (5 000 steps of 1 ms), and
``ButterflyVectorEnv`` steps many butterflies at once, each in its own
simulation of one mujoco.batch.Batch on the machine's threads
(``gymnasium.make_vec(id, num_envs)`` makes it, with the same keywords).

The physics is the compiled path's: papilio.aero for the air and
papilio.drive in its ``external`` mode for the wings, so each env step (one
control period, ``dt`` = 1 ms of flight) writes the action into the drive's
state and runs a Batch.rollout of that period; the drive maps the action onto
the commands, ramps the flapping modulation (within the config's
flight.stroke_*_rate limits, if set), feeds the servos forward, walks the course
and ends a flight as the tasks do, and at the period's end writes the
observation and the period's reward into its state (its OBSERVED and REWARD
slots, csrc/drive/reward.c), where the env reads them: an env step is a few
numpy calls beside the physics. The Python twins of both (papilio.flight.observation,
papilio.tasks.task's rewards) hold the drive's to 1e-12 (tests/test_env_twin.py).

**Action** ``Box(-1, 1, (6,), float32)``, dimensionless: feathering of the
left and right wing, flapping offset left and right, amplitude factor left and
right, each mapped linearly from [-1, 0] and [0, 1] onto [low, nominal] and
[nominal, high] of its range (papilio.control.controllers.ControllerParams:
feathering the joint's range around 0 rad, offset +/- 20 deg around 0 rad,
amplitude 0.6 to 1.6 around 1; papilio.drive's external mode maps them), so 0
flies the flapping curve unmodulated with feathering 0. A finite action outside
[-1, 1] is clipped to it (as MuJoCo clamps a control to its range); an action of
another shape, or one holding NaN or inf, raises EnvError naming the shape
expected. Nothing is reshaped.

**Observation** ``Box(low, high, (k,), float32)``: the task's mlp inputs in the
order of papilio.tasks.registry.TASKS[task].inputs, each divided by its scale
(papilio.control.signals.INPUTS): pitch and roll / (pi/2) rad, altitude / 0.1
m, flapping angle / (pi/2) rad, forward and vertical velocity / 2 and 1 m/s,
pitch, roll and yaw rate / 30, 30 and 10 rad/s, the flapping state (+1 up, -1
down), and for waypoints the next point's direction in the body frame (a unit
vector) and its distance / 1 m (for follow, the moving target's, where it is).
Bounds where they are known (OBSERVATION_BOUNDS: pitch within [-1, 1], roll
[-2, 2], the flapping state and the direction's components [-1, 1], the
distance [0, inf)); inf elsewhere. The flapping state is the curve's at the
step's time (step x dt), as the drive's network sees it. A butterfly whose state
is no longer finite observes zeros.

**Reward**, per step, the task's (papilio.tasks.task; the drive computes it): cruise, the step's time
within the altitude tolerance over the flight time, times the cruise fitness's
speed factor at the step's forward speed (a flight's rewards sum to about level
fraction x speed factor); waypoints, the gain in progress k + (1 - d / l) (k
points passed, d the distance to the next, l its leg), and on the last point
(T - t) / T (the sum is about the waypoints fitness H); follow, the step's
closeness dt / (1 + (d / r)^2) over the flight time (d the distance to the
target, r task.radius_m; the sum is the follow fitness H). **Termination**, the
task's ends: out of the altitude band, a numerical failure (a MuJoCo warning or
error, a state no longer finite, a body too fast), or the course's last point
passed (follow: losing the target ends nothing); **truncation** at the flight
time, or at ``max_episode_steps``. MuJoCo's warnings are kept off stdout and
out of MUJOCO_LOG.TXT while the env steps: they end the episode instead, with
``info["numerical_failure"]``.

**Start**, the task's (papilio.tasks.task.Task.episode_start), drawn from the
env's seeded np_random: the flight's start, the body's initial velocity offset
along x and z uniformly within ``start_spread_m_s`` (the config's
task.start_spread_m_s, 0.1 m/s, unless given; 0: the flight's own start), and
for waypoints a random course (papilio.flight.course.draw) unless one is fixed,
for follow a random path (papilio.flight.course.draw_path, as the config's
task.follow_* keys say). ``reset(options=...)`` takes for that episode alone
(RESET_OPTIONS): ``targets_m`` (K, 3) a course of as many points as the env's
(follow: a path of 256 points, task.follow_interval_s apart), m;
``velocity_m_s`` (3,) the body's initial velocity, world frame, m/s; ``qpos``
(nq,) and ``qvel`` (nv,) MuJoCo's whole start state (qvel in place of
velocity_m_s); in the vector env each also as one row per butterfly.

**Info** (INFO_KEYS), after reset and each step: ``reason``, why the episode
ended ('' while it goes on; papilio.flight.params' TIME, ALTITUDE, NUMERICAL,
COMPLETE; or 'max_episode_steps'), ``numerical_failure``, ``is_success`` (the
task's success: cruise, the flight time reached within the band; waypoints,
the last point passed), ``points_passed`` (waypoints), and each reward term as
``reward_<term>`` (cruise: level, speed_factor; waypoints: progress,
finishing_bonus; follow: closeness). The vector env gives each as an (n,) array
with its ``_key`` mask, as gymnasium's vector envs do.

**Episodes**: ButterflyEnv raises EnvError on a step after its episode ended
(call reset()); the vector env resets an ended butterfly on its next step
(gymnasium's next-step autoreset; that step's reward is 0), or with
``autoreset_mode=AutoresetMode.SAME_STEP`` in the step that ended it, the ended
episode's last observation and info in info["final_obs"] and info["final_info"]
(as gymnasium's SyncVectorEnv gives them). **Rendering**:
``rgb_array`` frames from MuJoCo's renderer on a camera following the
butterfly, the course drawn (its points as small spheres, the next one orange,
the legs from the start as lines); ``human`` (ButterflyEnv) in MuJoCo's viewer,
which needs a display, paced to real time. Each frame is one env step, so
``render_fps`` is 1 / dt (1 000): a clip of every step's frame plays in real
time; keep every k-th frame for 1 000 / k frames per second. Both envs pickle
and deep-copy (the copy is rebuilt from the run config and carries on from the
same state), and close() frees the Batch and the renderers.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from gymnasium.vector import AutoresetMode

from papilio.compiled import drive
from papilio.config import fast
from papilio.config import schema as config
from papilio.flight import course
from papilio.flight.params import ALTITUDE, COMPLETE, NUMERICAL, TIME, FlightParams
from papilio.tasks import registry as tasks

if TYPE_CHECKING:
    import mujoco

ENVS = {"papilio/Cruise-v0": "cruise", "papilio/Waypoints-v0": "waypoints",
        "papilio/Follow-v0": "follow"}
"""The registered ids and their tasks."""
ACTIONS = drive.EXTERNAL
"""What each action component sets (papilio.drive's external commands, in order)."""
DEFAULT_DURATION_S = 5.0
"""An episode's flight time unless given, s."""
COURSE_POINTS = 4
"""Points of a random course (Waypoints-v0; papilio.flight.course.draw)."""
TIME_ROUNDING_S = 1e-9
"""How far short of the flight time an episode's clock may stop and still be
truncated at it, s (the steps' sum of dt rounds)."""
OBSERVATION_BOUNDS = {"pitch": (-math.pi / 2, math.pi / 2), "roll": (-math.pi, math.pi),
                      "flap_state": (-1.0, 1.0), "target_forward": (-1.0, 1.0),
                      "target_left": (-1.0, 1.0), "target_up": (-1.0, 1.0),
                      "target_distance": (0.0, math.inf)}
"""The inputs whose range is known, in their field's unit (rad, m, 1): pitch is an
elevation, roll an atan2, the target's direction a unit vector; the others are
unbounded (the altitude leaves its band on an episode's last step)."""
STEP_LIMIT = "max_episode_steps"
"""info["reason"] of an episode truncated at max_episode_steps."""
REASONS = ("", TIME, ALTITUDE, NUMERICAL, COMPLETE, STEP_LIMIT)
"""info["reason"]'s values: '' while the episode goes on, else why it ended."""
RESET_OPTIONS = ("targets_m", "velocity_m_s", "qpos", "qvel")
"""What reset(options=...) takes (the module's docstring says each one's shape)."""
INFO_KEYS = ("reason", "numerical_failure", "is_success", "points_passed")
"""info's keys beside the reward terms (points_passed with a course of points only)."""


class EnvError(ValueError):
    """An environment cannot be made or used as asked; the message says what."""


STROKE_RATES = {"stroke_amplitude_rate_per_s": 10.0, "stroke_offset_rate_deg_s": 400.0}
"""The envs' limits on how fast an action may reshape the stroke: the fast mode's error
bounds hold only with such limits (docs/guides/fast-mode.md); without them random or
early policies blow up in the fast mode (7-10 of 16 linear CMA-ES candidates per
generation, 2026-12-21). The amplitude factor's and the offset's whole ranges still fit
in one 10 Hz wingbeat."""


def run_config_for(task: str, preset: str = "swallowtail", duration_s: float = DEFAULT_DURATION_S,
                   use_fast: bool = True) -> config.RunConfig:
    """The RunConfig of an env: the preset, the task with its mlp's inputs (a
    placeholder course for waypoints), the flight time, the stroke's rate limits
    (STROKE_RATES), the fast mode's step."""
    if task not in ENVS.values():
        raise EnvError(f"unknown task {task!r}; the environments fly: {', '.join(ENVS.values())}")
    table = {"preset": preset,
             "flight": {"duration_s": duration_s, "altitude_limit_m": 0.3, **STROKE_RATES},
             "controller": {"flap_amplitude_range": [0.6, 1.6]}}
    table["task"] = {"name": task}
    if tasks.TASKS[task].course and not tasks.TASKS[task].moving:
        table["task"]["targets_m"] = course.draw(np.random.default_rng(0), COURSE_POINTS).tolist()
    run_config = config.from_dict(table)
    return fast.apply(run_config) if use_fast else run_config


def check_arguments(num_envs, task, render_mode, max_episode_steps, autoreset_mode) -> None:
    """Raise EnvError naming the first of ButterflyVectorEnv's arguments that it cannot take."""
    if not (isinstance(num_envs, int) and num_envs >= 1):
        raise EnvError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if task not in ENVS.values():
        raise EnvError(f"unknown task {task!r}; the environments fly: {', '.join(ENVS.values())}")
    if render_mode not in ("rgb_array", None):
        raise EnvError(f"the vector env's render_mode must be None or 'rgb_array',"
                       f" got {render_mode!r}")
    if max_episode_steps is not None and not (
            isinstance(max_episode_steps, int) and max_episode_steps >= 1):
        raise EnvError(f"max_episode_steps must be an integer >= 1 or None,"
                       f" got {max_episode_steps!r}")
    modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    if autoreset_mode not in modes + tuple(mode.value for mode in modes):
        raise EnvError(f"autoreset_mode must be {' or '.join(mode.value for mode in modes)}"
                       f" (gymnasium.vector.AutoresetMode), got {autoreset_mode!r}")


def episode_steps(flight: FlightParams) -> int:
    """Env steps in a whole episode of a flight: its time over the control period."""
    return int(math.ceil(flight.duration_s / flight.control_dt_s - 1e-9))


def checked_actions(actions, shape: tuple[int, ...]) -> np.ndarray:
    """actions as an array of shape (rows of ACTIONS), as given (papilio.drive clips each
    to [-1, 1] as it maps it onto its command); raises EnvError naming the shape expected
    for another shape, a non-number, NaN or inf."""
    array = np.asarray(actions)
    if array.shape != shape:
        rows = "" if len(shape) == 1 else f"one row per butterfly ({shape[0]}), "
        raise EnvError(f"the action must have shape {shape}: {rows}{len(ACTIONS)} commands"
                       f" ({', '.join(ACTIONS)}) in [-1, 1]; got shape {array.shape}")
    if array.dtype.kind not in "iuf":
        raise EnvError(f"the action must hold real numbers in [-1, 1], shape {shape};"
                       f" got dtype {array.dtype}")
    if not np.isfinite(array).all():
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise EnvError(f"the action holds {array[where]} at {list(where)}: each of its"
                       f" {shape} commands must be a finite number in [-1, 1]")
    return array


def checked_reset_options(options: dict, count: int, num_envs: int, ntarget: int, task: str,
                          model: "mujoco.MjModel") -> dict[str, np.ndarray]:
    """reset()'s options for count butterflies of an env of num_envs, whose task flies a
    course of ntarget points (0: none), checked, each as (count, ...) rows; raises
    EnvError naming an unknown option, or one of the wrong shape or not finite."""
    if not isinstance(options, dict):
        raise EnvError(f"options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise EnvError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; the"
                       f" env takes: {', '.join(RESET_OPTIONS)}")
    if "qvel" in options and "velocity_m_s" in options:
        raise EnvError("give the start's velocity as velocity_m_s or within qvel, not both")
    if "targets_m" in options and not ntarget:
        raise EnvError(f"the reset option targets_m is a course: the {task} task flies none")
    shapes = {"targets_m": (ntarget, 3), "velocity_m_s": (3,), "qpos": (model.nq,),
              "qvel": (model.nv,)}
    units = {"targets_m": "m", "velocity_m_s": "m/s", "qpos": "MuJoCo's qpos",
             "qvel": "MuJoCo's qvel"}
    given = {}
    for name, value in options.items():
        shape = shapes[name]
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            array = None
        if array is None or array.shape not in (shape, (count, *shape)):
            rows = f" or ({count}, {', '.join(map(str, shape))})" if num_envs > 1 else ""
            got = "" if array is None else f", got shape {array.shape}"
            raise EnvError(f"the reset option {name} must have shape {shape}{rows}"
                           f" ({units[name]}){got}")
        if not np.isfinite(array).all():
            raise EnvError(f"the reset option {name} must hold finite numbers ({units[name]})")
        given[name] = np.broadcast_to(array, (count, *shape))
    return given
