"""The README's study scripts run, and their physics has the expected signs."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

from papilio.config import schema as config
from papilio.control import controllers

STUDIES = pathlib.Path(__file__).resolve().parents[1] / "studies"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tow_test_drags_the_body_and_flaps_the_wings():
    eq1_speed = _load("eq1_speed")
    run = config.RunConfig()
    weights = np.zeros(controllers.NeuralFeathering.NWEIGHT)  # feathering at mid-range
    wings_still, body_still = eq1_speed.tow(run, weights, 0.0, 0.0, "eq1", wingbeats=1)
    wings, body = eq1_speed.tow(run, weights, 0.0, 3.0, "eq1", wingbeats=1)
    assert np.allclose(body_still, 0, atol=1e-12)  # no stream, the body feels nothing
    assert body[0] < 0  # a stream along -x relative to it drags it back
    assert abs(wings_still[2]) > 1e-4  # the wings beat: a vertical force of 0.1 mN or more
    _, body_qs = eq1_speed.tow(run, weights, 0.0, 3.0, "quasisteady", wingbeats=1)
    np.testing.assert_allclose(body_qs, body, rtol=1e-12)  # the body keeps eq. 1


def test_cruise_figures_of_a_flight(tmp_path):
    from papilio import cli
    cruise_figures = _load("cruise_figures")
    settings = tmp_path / "long.toml"
    settings.write_text("[flight]\nduration_s = 1.5\ndt_s = 1e-4\naltitude_limit_m = 100.0\n")
    run = tmp_path / "run"
    assert cli.main(["fly", "--config", str(settings), "--out", str(run), "--quiet",
                     "--record-dt", "1e-4"]) == 0  # every step: the force's mean is exact
    result = cruise_figures.figures(run)
    assert result["stroke amplitude (deg)"] == pytest.approx(165.0, abs=0.5)  # -75 ... +90
    tip_speed = 2 * np.radians(result["stroke amplitude (deg)"]) * 10.0 * 0.055
    assert result["advance ratio"] == pytest.approx(result["forward speed (m/s)"] / tip_speed)
    assert 0 <= result["time within 0.05 m (fraction)"] <= 1
    assert np.isfinite(result["vertical force / weight (wingbeat mean)"])
    sampled = tmp_path / "sampled"  # every 1 ms: the force's mean is not given
    assert cli.main(["fly", "--config", str(settings), "--out", str(sampled), "--quiet"]) == 0
    assert np.isnan(cruise_figures.figures(sampled)["vertical force / weight (wingbeat mean)"])
    cruise_figures.plot([run, sampled], tmp_path / "cruise.png")
    assert (tmp_path / "cruise.png").stat().st_size > 10_000


def test_flapping_in_vacuum_has_a_first_order_bias_of_the_velocity_terms():
    """Pinned at the default settings: in vacuum the whole butterfly falls 0.25 %
    of g faster than free fall under Euler (and implicitfast), twice that at twice
    the step, and as much slower under the full implicit integrator, which takes
    the velocity-dependent forces' derivatives: a first-order error of how the
    step treats them, not a force."""
    vacuum_bias = _load("vacuum_bias")
    paper_dt = 1e-4 / 1.2
    euler = vacuum_bias.bias(paper_dt, "Euler", duration_s=0.3)
    assert -0.0027 < euler < -0.0022
    assert vacuum_bias.bias(2 * paper_dt, "Euler", duration_s=0.3) == pytest.approx(
        2 * euler, rel=0.02)
    assert vacuum_bias.bias(paper_dt, "implicit", duration_s=0.3) == pytest.approx(
        -euler, rel=0.02)


def test_the_vacuum_bias_vanishes_for_strokes_symmetric_in_time():
    """It is the net of the up- and downstroke's errors: none where they take
    equal times, reversed where the upstroke is the faster one."""
    vacuum_bias = _load("vacuum_bias")
    paper_dt = 1e-4 / 1.2
    quick_down = vacuum_bias.bias(paper_dt, curve=vacuum_bias.stroke_curve(0.375))
    symmetric = vacuum_bias.bias(paper_dt, curve=vacuum_bias.stroke_curve(0.5))
    quick_up = vacuum_bias.bias(paper_dt, curve=vacuum_bias.stroke_curve(0.625))
    assert quick_down < -0.002
    assert abs(symmetric) < 1e-5
    assert quick_up == pytest.approx(-quick_down, rel=0.01)


def test_a_fast_runs_best_network_replays_on_the_python_path(tmp_path):
    from papilio import cli
    fast_replay = _load("fast_replay")
    run = tmp_path / "fast"
    assert cli.main(["optimize", "--fast", "--duration", "0.1", "--particles", "3",
                     "--iterations", "2", "--out", str(run), "--quiet"]) == 0
    result = fast_replay.replay(run)
    # the optimiser flew the compiled path; the replay flies Python's: the same H
    assert result["own settings"]["ratio"] == pytest.approx(1.0, abs=1e-9)
    assert {"paper dt, the run's servos", "paper-dt mode", "converged (paper dt / 4)",
            "paper dt / 4, the run's servos"} <= set(result)
    rows = _load("step_cliff").cliff(run)
    assert [(r["dt_multiple"], r["corrected"]) for r in rows] == [
        (k, c) for k in (6, 4, 3, 2, 1) for c in (True, False)]
    best = json.loads((run / "summary.json").read_text())["final_best_H"]
    assert rows[0]["H"] == best  # six corrected paper steps: the run's own flight, compiled
    # one paper step without the corrections: the replay's, which takes the paper's numerics
    assert rows[-1]["H"] == pytest.approx(result["paper dt, the run's servos"]["H"], rel=1e-9)


def _load_task_study(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / "tasks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_task_studies_scripts_read_their_runs(tmp_path):
    from papilio import cli
    run = tmp_path / "course"
    # the study's config on the model this test's figures were measured on: its wings
    # without their air's armature and its feathering commands held. Each of the two
    # makes these random networks amplify the two paths' roundings beyond the 1e-4 below
    # (ramped: 1e-17 rad in the first commands grows to 5e-4 of H by 0.3 s)
    generalise = tmp_path / "generalise.toml"
    generalise.write_text((STUDIES / "tasks" / "generalise.toml").read_text().replace(
        "[flight]\n", '[flight]\ncommand_shape = "hold"\n', 1)
        + "\n[aero]\nadded_inertia = false\n")
    assert cli.main(["optimize", "--fast", "--config", str(generalise),
                     "--duration", "0.3", "--particles", "2", "--iterations", "1",
                     "--out", str(run), "--quiet"]) == 0
    unseen = _load_task_study("unseen").fly(run, seed=5, count=2)
    for path in ("compiled", "python", "paper_dt"):
        assert unseen[path]["success_rate"] == unseen[path]["done"] / 2
        assert len(unseen[path]["passed"]) == 2
    # a run trained on random courses replays as the optimiser scored it: the mean over
    # them (one course's H is another number). The two paths' roundings differ, and these
    # flights amplify that: a course point moved by 1e-15 m moves H by up to 1e-5.
    replay = _load("fast_replay").replay(run)
    assert replay["own settings"]["ratio"] == pytest.approx(1.0, abs=1e-4)
    gust = tmp_path / "gust"
    assert cli.main(["fly", "--config", str(STUDIES / "tasks" / "gust.toml"), "--duration",
                     "1.6", "--out", str(gust), "--quiet"]) == 0
    deviation = _load_task_study("deviation").deviation(gust)
    assert deviation["gust"] == "1-cos" and deviation["flown_s"] > 0
    fly = tmp_path / "fly"
    assert cli.main(["fly", "--weights", str(run), "--out", str(fly), "--quiet"]) == 0
    _load_task_study("figures").course_figure(fly, tmp_path)
    _load_task_study("figures").gust_figure([gust], tmp_path)
    assert (tmp_path / "waypoints.png").stat().st_size > 1000
    assert (tmp_path / "gust.png").stat().st_size > 1000


def test_the_follow_study_measures_the_shipped_network(tmp_path):
    from papilio.control import networks
    study = _load_task_study("follow")
    result, tracks = study.fly(networks.resolve("follow"), seed=5, count=2)
    for kind in ("sway", "wander"):
        got, alone = result[kind]["python"], result[kind]["flapping_only"]
        assert len(got["H"]) == 2 and got["mean_distance_m"] < alone["mean_distance_m"]
        assert 0 <= got["time_within_100mm"] <= got["time_within_200mm"] <= 1
        # the compiled path's flights part from the Python path's by rounding, which a
        # turning flight grows (docs/guides/tasks.md): both follow better than none
        assert min(got["mean_H"], result[kind]["compiled_mean_H"]) > 2 * alone["mean_H"]
    study.plot(tracks, 0.02, tmp_path / "follow.png")
    assert (tmp_path / "follow.png").stat().st_size > 1000


def test_a_mirrored_waypoints_network_flies_the_gust_course(tmp_path):
    from papilio import cli
    run = tmp_path / "mirror"
    assert cli.main(["optimize", "--fast", "--config",
                     str(STUDIES / "tasks" / "generalise_mirror.toml"), "--duration", "0.2",
                     "--particles", "2", "--iterations", "1", "--out", str(run), "--quiet"]) == 0
    gust = tmp_path / "gust_course"
    assert cli.main(["fly", "--fast", "--weights", str(run), "--config",
                     str(STUDIES / "tasks" / "gust_course.toml"), "--duration", "1.2",
                     "--out", str(gust), "--quiet"]) == 0
    deviation = _load_task_study("deviation").deviation(gust)
    assert deviation["gust"] == "1-cos" and deviation["gust_velocity_m_s"] == [0.0, 0.5, 0.0]
    assert deviation["flown_s"] > 0


@pytest.mark.parametrize("path", sorted(STUDIES.rglob("*.toml")),
                         ids=lambda path: str(path.relative_to(STUDIES)))
def test_every_study_config_loads(path):
    # a study's config (or sweep spec) that no longer fits papilio fails here
    if "[sweep]" in path.read_text():
        from papilio.experiments import sweep_spec
        sweep_spec.load_spec(path)
    else:
        config.load(path)


def test_the_random_strokes_study_counts_over_its_env_steps(monkeypatch):
    study = _load("random_strokes")
    monkeypatch.setattr(study, "ENVS", 2)
    monkeypatch.setattr(study, "STEPS", 5)
    monkeypatch.setattr(study, "REPEATS", 1)
    settings = study.settings()
    assert len(settings) == 3
    count, steps = study.blowups(next(iter(settings.values())), seed=0)
    assert steps == 10 and 0 <= count <= 2


def test_the_held_force_error_is_eulers_velocity_belonging_half_a_step_back(monkeypatch):
    """At six paper steps: the curve's angle with Euler's mean rate over the last step
    is off by over 1 % of the weight; the same rate with the angle half a step back is
    within 0.1 %, as the exactly prescribed curve is."""
    monkeypatch.syspath_prepend(str(STUDIES))  # it imports convergence, its neighbour
    study = _load("held_force_kinematics")
    reference, _, _ = study.held(0.25)
    secant, _, _ = study.held(6, "secant")
    midpoint, _, _ = study.held(6, "midpoint")
    prescribed, _, _ = study.held(6, "prescribed")
    assert secant - reference > 0.01
    assert abs(midpoint - reference) < 0.001 and abs(prescribed - reference) < 0.001
