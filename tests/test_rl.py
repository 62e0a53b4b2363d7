"""studies/ppo.py: the PPO recipe's config, its zero-action baseline and its outputs; the
training itself only where stable-baselines3 is installed (the rl extra)."""

import importlib.util
import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from papilio import env

STUDIES = pathlib.Path(__file__).resolve().parents[1] / "studies"


def _ppo():
    spec = importlib.util.spec_from_file_location("ppo", STUDIES / "ppo.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_recipes_config_changes_the_control_period_alone():
    ppo = _ppo()
    base = env.run_config_for("cruise")
    rc = ppo.run_config("cruise", 20.0)
    assert rc.flight.control_dt_s == pytest.approx(0.02)
    assert rc.flight.dt_s == base.flight.dt_s  # the fast mode's step
    for name, rate in env.STROKE_RATES.items():
        assert getattr(rc.flight, name.replace("_deg_s", "_rad_s")) == pytest.approx(
            math.radians(rate) if name.endswith("_deg_s") else rate)
    assert rc.aero == base.aero and rc.task == base.task and rc.controller == base.controller
    flight_env = ppo.make_env("waypoints", 20.0)
    assert flight_env.unwrapped.dt == pytest.approx(0.02)
    assert flight_env.spec.id == "papilio/Waypoints-v0"
    with pytest.raises(env.EnvError, match="control_ms must be a whole multiple"):
        ppo.run_config("cruise", 0.3)  # the physics step is 0.5 ms
    with pytest.raises(env.EnvError, match="task must be one of"):
        ppo.run_config("hover")


def test_the_zero_action_flies_as_the_registered_env_at_1_ms():
    """The baseline the criterion compares with: the zero action leaves the band after
    about 1.6 s, and the longer control period changes its flight by less than a step."""
    ppo = _ppo()
    import gymnasium
    long = ppo.evaluate(ppo.make_env("cruise"), ppo.zero_action, seeds=(1000,))
    short = ppo.evaluate(gymnasium.make("papilio/Cruise-v0"), ppo.zero_action, seeds=(1000,))
    assert list(long["reason"]) == list(short["reason"]) == ["altitude"]
    assert 1.0 < short["time_s"][0] < 2.5
    assert abs(long["time_s"][0] - short["time_s"][0]) <= 0.02 + 1e-9
    assert long["return"][0] == pytest.approx(short["return"][0], rel=0.02)


def test_evaluate_sums_the_envs_rewards_over_whole_episodes():
    ppo = _ppo()
    flight_env = ppo.make_env("cruise")
    rng = np.random.default_rng(0)
    flown = ppo.evaluate(flight_env, lambda o: rng.uniform(-0.2, 0.2, 6), seeds=(3,))
    rng = np.random.default_rng(0)
    flight_env.reset(seed=3)
    total, steps, ended = 0.0, 0, False
    while not ended:
        _, reward, terminated, truncated, _ = flight_env.step(rng.uniform(-0.2, 0.2, 6))
        total, steps, ended = total + reward, steps + 1, terminated or truncated
    assert flown["return"][0] == total
    assert flown["time_s"][0] == pytest.approx(steps * 0.02)


def test_the_command_line_names_a_bad_flag(capsys):
    ppo = _ppo()
    args = ppo.arguments(["--task", "waypoints", "--steps", "1000"])
    assert args.out == pathlib.Path("runs/ppo/waypoints") and args.control_ms == 20.0
    for argv, flag in ((["--steps", "0"], "--steps"), (["--control-ms", "0.3"], "--control-ms"),
                       (["--gamma", "1.5"], "--gamma"), (["--task", "hover"], "--task"),
                       (["--vec", "subproc"], "--vec")):
        with pytest.raises(SystemExit):
            ppo.arguments(argv)
        assert flag in capsys.readouterr().err


def test_write_gives_the_curve_the_result_and_the_plot(tmp_path):
    ppo = _ppo()
    rows = [{"steps": 0, "wall_s": 0.0, "train_return": math.nan, "return": 0.1, "time_s": 1.6},
            {"steps": 100, "wall_s": 1.0, "train_return": 0.2, "return": 0.3, "time_s": 5.0}]
    result = {"env_id": "papilio/Cruise-v0", "control_ms": 20.0,
              "zero_action": {"mean_return": 0.1}}
    ppo.write(tmp_path, rows, result)
    assert (tmp_path / "curve.csv").read_text().splitlines()[2] == "100,1.0,0.2,0.3,5.0"
    assert json.loads((tmp_path / "result.json").read_text()) == result
    assert (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"


def _run(*argv: str) -> None:
    """Run argv in a Python process of its own (torch's triton loaded after Mesa's GL, as
    the rendering tests leave this one, crashes the process: docs/guides/gym.md)."""
    result = subprocess.run([sys.executable, *argv], capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]


def test_the_recipe_trains_a_few_steps(tmp_path):
    pytest.importorskip("stable_baselines3")
    ppo = _ppo()
    out = tmp_path / "run"
    _run(str(STUDIES / "ppo.py"), "--task", "cruise", "--steps", "256", "--envs", "2",
         "--n-steps", "64", "--eval-every", "128", "--eval-seeds", "1000", "--out", str(out))
    result = json.loads((out / "result.json").read_text())
    assert result["steps"] == 256 and result["eval_seeds"] == [1000]
    zero = ppo.evaluate(ppo.make_env("cruise"), ppo.zero_action, seeds=(1000,))
    assert result["zero_action"]["return"] == zero["return"].tolist()
    assert result["ratio"] == pytest.approx(result["policy"]["mean_return"]
                                            / result["zero_action"]["mean_return"])
    whole = result["policy"]["reason"][0] in ("time", "course_complete")
    assert result["criterion_met"] == (result["ratio"] >= ppo.CRITERION and whole)
    rows = (out / "curve.csv").read_text().splitlines()
    assert rows[0] == "steps,wall_s,train_return,return,time_s"
    assert len(rows) == 1 + 3  # at 2, 128 and 256 steps
    for name in ("result.json", "curve.png", "model.zip", "vecnormalize.pkl"):
        assert (out / name).stat().st_size > 0
    _run(str(STUDIES / "ppo.py"), "--task", "cruise", "--evaluate", "--eval-seeds", "1000",
         "--out", str(out))
    again = json.loads((out / "evaluation.json").read_text())
    assert again["policy"]["mean_return"] == result["policy"]["mean_return"]  # the saved one
    assert again["zero_action"]["mean_return"] == result["zero_action"]["mean_return"]
    with pytest.raises(SystemExit, match="--task cruise"):
        ppo.evaluate_saved(ppo.arguments(["--task", "waypoints", "--evaluate", "--out", str(out)]))


def test_sb3s_infos_carry_the_ended_episodes_last_observation_and_info():
    """papilio.env.sb3.step_infos (no stable-baselines3 needed): a SAME_STEP vector env's
    info as SB3's per-env dicts, as its DummyVecEnv gives them."""
    from gymnasium.vector import AutoresetMode

    from papilio.env import sb3
    vector = env.ButterflyVectorEnv(2, "cruise", duration_s=0.004, nthread=1,
                                    autoreset_mode=AutoresetMode.SAME_STEP)
    vector.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, info = vector.step(np.zeros((2, 6)))
        infos = sb3.step_infos(info, terminated, truncated)
        assert [set(i) for i in infos] == [{"reason", "numerical_failure", "is_success",
                                            "reward_level", "reward_speed_factor"}] * 2
        assert infos[0]["reward_level"] == info["reward_level"][0]
    observation, _, terminated, truncated, info = vector.step(np.zeros((2, 6)))
    infos = sb3.step_infos(info, terminated, truncated)
    assert truncated.all() and not terminated.any()
    for i in range(2):
        assert infos[i]["reason"] == "time" and infos[i]["TimeLimit.truncated"] is True
        np.testing.assert_array_equal(infos[i]["terminal_observation"], info["final_obs"][i])
        assert not np.array_equal(infos[i]["terminal_observation"], observation[i])
    with pytest.raises(AttributeError, match="no attribute 'Nothing'"):
        sb3.Nothing


def test_ppo_trains_on_the_papilio_vec_env():
    """SB3's VecEnv over one ButterflyVectorEnv: its steps, dones and resets as SB3 takes
    them, and a few PPO steps through it."""
    pytest.importorskip("stable_baselines3")
    _run("-c", """
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor
from papilio.env import sb3

venv = sb3.ButterflyVecEnv(2, "cruise", duration_s=0.004, nthread=1)
venv.seed(4)
first = venv.reset()
assert first.shape == (2, 7) and first.dtype == np.float32
for step in range(4):
    venv.step_async(np.zeros((2, 6), dtype=np.float32))
    observation, reward, dones, infos = venv.step_wait()
assert dones.all() and reward.dtype == np.float32
assert all("terminal_observation" in info for info in infos)
assert venv.get_attr("dt") == [venv.vector.dt] * 2
model = PPO("MlpPolicy", VecMonitor(venv), n_steps=32, batch_size=32, seed=0, device="cpu",
            verbose=0)
model.learn(64)
assert model.num_timesteps == 64 and len(model.ep_info_buffer) > 0
venv.close()
""")
