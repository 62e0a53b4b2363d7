"""`papilio fly`, `model` and `stability` end to end, and their errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from papilio import cli
from papilio.config import schema as config
from papilio.config import factory
from papilio.runs import folders as runs

SHORT = ["--duration", "0.2", "--quiet"]


def fly(tmp_path, *args, name="run"):
    out = tmp_path / name
    return cli.main(["fly", "--out", str(out), *args]), out


def test_fly_writes_the_run_folder(tmp_path):
    code, out = fly(tmp_path, *SHORT)
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert names == {runs.CONFIG, runs.TRAJECTORY, runs.SUMMARY,
                     *runs.FLY_PLOTS}
    summary = json.loads((out / runs.SUMMARY).read_text())
    for key in ("sim_time_s", "steps", "terminated", "final_x_m", "final_z_m", "min_z_m",
                "final_pitch_deg", "initial_pitch_deg", "mean_forward_speed_mps", "wall_s"):
        assert key in summary
    assert summary["steps"] == 2400 and summary["terminated"] == "time"
    assert summary["sim_time_s"] == pytest.approx(0.2)
    trajectory = np.load(out / runs.TRAJECTORY)
    assert trajectory["com_m"].shape == (201, 3)
    assert np.isfinite(trajectory["com_m"]).all()
    for plot in runs.FLY_PLOTS:
        assert (out / plot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_config_reruns_to_the_same_bits(tmp_path):
    code, first = fly(tmp_path, *SHORT, name="first")
    assert code == 0
    code, second = fly(tmp_path, "--config", str(first / runs.CONFIG), "--quiet",
                       name="second")
    assert code == 0
    a, b = np.load(first / runs.TRAJECTORY), np.load(second / runs.TRAJECTORY)
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key])


def test_existing_folder_is_not_overwritten(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "keep.txt").write_text("mine")
    code, out = fly(tmp_path, *SHORT)
    assert code == 2 and "--overwrite" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"
    code, out = fly(tmp_path, *SHORT, "--overwrite")
    assert code == 0 and not (out / "keep.txt").exists()


@pytest.mark.parametrize("toml, message", [
    ("[butterfly]\nwing_colour = 'blue'\n", "unknown config key butterfly.wing_colour"),
    ("speed = 3\n", "unknown config key 'speed'"),
    ("[butterfly]\nbody_mass_kg = -0.1\n", "butterfly.body_mass_kg must be a number in [1e-09, 1e+06]"),
    ("[butterfly]\nbody_mass_kg = 'heavy'\n", "butterfly.body_mass_kg must be a number"),
    ("[flight]\ndt_s = 0.0\n", "flight.dt_s must be a number in [1e-06, 0.01] (s)"),
    ("[flapping]\nkeyframes = '/nonexistent/curve.csv'\n", "cannot read"),
    ("[butterfly]\nflap_range_deg = [-60, 90]\n", "flap_range_deg"),
    ("[aero]\ncd = -2.2\n", "aero.cd must be a number >= 0"),
    ("preset = 'monarch'\n", "ooe2009"),
    ("[flight\n", "not valid TOML"),
])
def test_bad_config_names_the_field_and_writes_nothing(tmp_path, capsys, toml, message):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    code, out = fly(tmp_path, "--config", str(path), "--quiet")
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]  # no staging left behind


def test_bad_command_line_values_exit_non_zero():
    result = subprocess.run([sys.executable, "-m", "papilio.cli", "fly", "--dt", "-1"],
                            capture_output=True, text=True)
    assert result.returncode != 0 and "--dt" in result.stderr and "> 0" in result.stderr


def test_default_config_round_trips():
    default = config.RunConfig()
    text = config.dumps(default)
    import tomllib
    assert config.from_dict(tomllib.loads(text)) == default


def test_stability_prints_the_binding_bound(capsys):
    assert cli.main(["stability"]) == 0
    text = capsys.readouterr().out
    assert "paper model" in text and "scaled x100" in text
    assert text.count("binding: dt <") == 2


def test_model_command_writes_loadable_mjcf(tmp_path, capsys):
    out = tmp_path / "sub" / "b.xml"
    assert cli.main(["model", "--out", str(out)]) == 0
    assert "mujoco.viewer" in capsys.readouterr().out
    import mujoco
    m = mujoco.MjModel.from_xml_path(str(out))
    # the body, two wings, and the bodies that carry their looks (no mass, no panels)
    assert m.nbody == 8 and m.nplugin == 2  # papilio.aero and papilio.drive
    assert (out.parent / "look_papilio_xuthus.png").is_file() and m.ntex == 3  # beside it
    assert m.key("start").qpos[2] == 1.0  # the flight's start, to reset to
    bare = tmp_path / "bare.xml"
    assert cli.main(["model", "--no-drive", "--out", str(bare)]) == 0
    assert mujoco.MjModel.from_xml_path(str(bare)).nplugin == 1


def test_streamed_trajectory_holds_the_bits_of_the_whole_flight(tmp_path, butterfly, curve):
    # 30 s of flight: the samples reach the file in many blocks and the plots get a
    # thinned copy (PLOT_SAMPLES), while trajectory.npz keeps every sample
    path = tmp_path / "long.toml"
    path.write_text("[flight]\nduration_s = 30.0\ndt_s = 1e-4\naltitude_limit_m = 1000.0\n")
    code, out = fly(tmp_path, "--config", str(path), "--quiet")
    assert code == 0
    run_config = config.load(out / runs.CONFIG)
    fine, _ = factory.build(run_config)
    from papilio.flight import trajectory
    from papilio.flight.flights import Flights
    record = Flights(fine, curve, run_config.flight, nthread=1).run(1)
    stored = np.load(out / runs.TRAJECTORY)
    expected = trajectory.arrays(record)
    assert list(stored.keys()) == list(expected)
    for key, value in expected.items():
        np.testing.assert_array_equal(stored[key], value, err_msg=key)
    assert stored["time_s"].shape == (30_001,)
    summary = json.loads((out / runs.SUMMARY).read_text())
    from papilio.flight import analysis
    for key, value in analysis.flight_summary(record).items():
        assert summary[key] == value, key


def test_a_trajectory_too_large_for_the_disk_is_refused_with_the_numbers(tmp_path, capsys):
    code, out = fly(tmp_path, "--duration", "86400", "--dt", "1e-6", "--record-dt", "1e-6",
                    "--quiet")
    assert code == 2
    error = capsys.readouterr().err
    assert "86,400,000,001 samples" in error and "GB free" in error
    assert "flight.duration_s" in error and "flight.record_dt_s" in error
    assert list(tmp_path.iterdir()) == []


def test_a_time_step_below_the_bound_is_refused(tmp_path, capsys):
    code, out = fly(tmp_path, "--dt", "1e-12", "--duration", "1", "--quiet")
    assert code == 2 and "flight.dt_s must be a number in [1e-06, 0.01]" in capsys.readouterr().err
    assert not out.exists()
