"""The fast mode: its settings, its error bounds, and its command-line flag."""

import importlib.util
import json
import pathlib
import sys

import numpy as np
import pytest

from papilio import cli
from papilio.config import schema as config, fast
from papilio.runs import folders as runs

STUDIES = pathlib.Path(__file__).resolve().parents[1] / "studies"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _convergence():
    return _load("convergence")


@pytest.mark.parametrize("preset", ["ooe2009", "swallowtail"])
def test_the_fast_mode_sets_the_step_the_servos_and_the_compiled_path(preset):
    run = fast.apply(config.from_dict({"preset": preset}))
    assert run.flight.dt_s == pytest.approx(6e-4 / 1.2)  # six paper steps
    assert run.flight.steps(run.flight.control_dt_s, "control_dt_s") == 2
    assert run.servo.natural_frequency_rad_s == 3000.0
    assert (run.aero.pose, run.aero.momentum) == ("midpoint", True)
    assert run.optimize.compiled
    assert run.flight.dt_s * run.servo.natural_frequency_rad_s < 2  # the servos' bound
    assert config.from_dict({"preset": preset}).flight.dt_s == pytest.approx(1e-4 / 1.2)


def test_the_fast_mode_stays_within_its_bounds():
    """On the paper's butterfly, whose vacuum bias is ten times the swallowtail's:
    each measure against a quarter of the paper's step, with the same servos."""
    study = _convergence()
    reference = study.Setting(study.REFERENCE_DT_S, fast.FAST_SERVO_RAD_S)
    quick = study.Setting(fast.FAST_DT_S, fast.FAST_SERVO_RAD_S, corrected=True)
    weight = config.from_dict({}).butterfly.total_mass_kg * 9.81
    force = np.linalg.norm(study.held_force("ooe2009", quick)
                           - study.held_force("ooe2009", reference)) / weight
    assert force < fast.BOUNDS["force_error_of_weight"]
    assert abs(study.vacuum_bias("ooe2009", quick)) < fast.BOUNDS["vacuum_bias_of_g"]
    gap = np.linalg.norm(study.track("ooe2009", quick, 0.1)
                         - study.track("ooe2009", reference, 0.1), axis=1).max()
    assert gap * 1e3 < fast.BOUNDS["track_error_mm_0.1s"]
    h_fast, _ = study.cruise_fitness(quick)
    h_reference, _ = study.cruise_fitness(reference)
    assert abs(h_fast / h_reference - 1) < fast.BOUNDS["cruise_H_change"]


def test_a_stroke_reshaped_in_one_control_step_breaks_the_track_bound_a_rate_limit_keeps():
    """Amplitude 1.6 from the curve's 1 in the first 1 ms moves the wing 30 deg in
    that millisecond; the fast mode's track over 0.1 s is then 3.6 mm from the converged
    one's (0.38 mm for the unmodulated stroke). Limited to 10 /s (the whole range in a
    wingbeat), the reshaping spreads over 60 ms and the track is 0.45 mm off again."""
    study = _load("stroke_rate")
    gaps = {row["amplitude_rate_per_s"]: row["track_mm_0.1s"]
            for rate in (np.inf, 10.0)
            for row in study.errors(1.6, rate, multiples=(fast.FAST_MULTIPLE,),
                                    corrected=True)}
    assert gaps[np.inf] > 3 * fast.BOUNDS["track_error_mm_0.1s"]
    assert gaps[10.0] < fast.BOUNDS["track_error_mm_0.1s"]


def test_fly_fast_records_the_fast_settings(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["fly", "--fast", "--duration", "0.05", "--out", str(out), "--quiet"]) == 0
    run = config.load(out / runs.CONFIG)
    assert run.flight.dt_s == pytest.approx(fast.FAST_DT_S)
    assert run.servo.natural_frequency_rad_s == fast.FAST_SERVO_RAD_S
    assert json.loads((out / runs.SUMMARY).read_text())["terminated"] == "time"


def test_fast_and_dt_do_not_mix(tmp_path, capsys):
    code = cli.main(["fly", "--fast", "--dt", "1e-4", "--out", str(tmp_path / "r")])
    assert code == 2
    assert "--fast or --dt" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("table, unlimited", [
    ({}, False),  # the paper's network sets the feathering only
    ({"controller": {"kind": "mlp"}}, True),
    ({"controller": {"kind": "mlp"}, "flight": {"stroke_amplitude_rate_per_s": 10.0}}, True),
    ({"controller": {"kind": "mlp"}, "flight": {"stroke_amplitude_rate_per_s": 10.0,
                                                "stroke_offset_rate_deg_s": 400.0}}, False),
    ({"controller": {"kind": "mlp", "outputs": ["feathering_left", "flap_amplitude_left"]},
      "flight": {"stroke_amplitude_rate_per_s": 10.0}}, False),
    ({"controller": {"kind": "mlp", "outputs": ["feathering"]}}, False),
])
def test_the_fast_mode_tells_a_stroke_reshaped_without_a_limit(table, unlimited):
    assert fast.unlimited_stroke(config.from_dict(table)) == unlimited


def test_fly_fast_warns_of_a_stroke_without_a_rate_limit(tmp_path, capsys):
    settings = tmp_path / "mlp.toml"
    settings.write_text('[controller]\nkind = "mlp"\n')
    assert cli.main(["fly", "--fast", "--config", str(settings), "--duration", "0.01",
                     "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert "reshapes the stroke with no rate limit" in capsys.readouterr().err
    settings.write_text('[controller]\nkind = "mlp"\n[flight]\nstroke_amplitude_rate_per_s = 10.0'
                        '\nstroke_offset_rate_deg_s = 400.0\n')
    assert cli.main(["fly", "--fast", "--config", str(settings), "--duration", "0.01",
                     "--out", str(tmp_path / "s"), "--quiet"]) == 0
    assert "rate limit" not in capsys.readouterr().err


def test_optimize_fast_warns_of_a_controller_given_on_the_command_line(tmp_path, capsys):
    # --controller mlp is applied after the config: the warning sees the final network
    assert cli.main(["optimize", "--fast", "--controller", "mlp", "--fitness", "cruise",
                     "--optimizer", "cmaes", "--particles", "2", "--iterations", "1",
                     "--duration", "0.01", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert "reshapes the stroke with no rate limit" in capsys.readouterr().err
