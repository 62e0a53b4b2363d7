"""Networks shipped with papilio: `papilio fly --preset swallowtail --weights cruise`."""

import json

import numpy as np
import pytest

from papilio import cli
from papilio.config import schema as config
from papilio.control import networks
from papilio.experiments import optimization
from papilio.flight import course
from papilio.runs import folders as runs


def test_the_cruise_network_ships_with_its_config_and_source():
    assert "cruise" in networks.names()
    folder = networks.resolve("cruise")
    assert folder.parent == networks.NETWORK_DIR
    run_config = config.load(folder / runs.CONFIG)
    assert run_config.preset == "swallowtail"
    assert run_config.controller.kind == "mlp"
    weights = optimization.load_weights(folder, run_config.controller)
    assert weights.shape == (run_config.controller.nweight,)
    assert (folder / "SOURCE").read_text().strip()


def test_a_run_folder_of_that_name_comes_first(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cruise").mkdir()
    assert networks.resolve("cruise") == tmp_path.joinpath("cruise").relative_to(tmp_path)
    assert networks.resolve("no-such-network").name == "no-such-network"


def test_the_cruise_network_flies_level_for_ten_seconds(tmp_path):
    """The shipped network, replayed as a newcomer would: the whole 10 s within
    0.05 m of the starting altitude, at a butterfly's 1-3 m/s."""
    out = tmp_path / "cruise"
    assert cli.main(["fly", "--preset", "swallowtail", "--weights", "cruise", "--out", str(out),
                     "--quiet", "--threads", "2"]) == 0
    summary = json.loads((out / runs.SUMMARY).read_text())
    assert summary["terminated"] == "time" and summary["sim_time_s"] == pytest.approx(10.0)
    with np.load(out / runs.TRAJECTORY) as arrays:
        altitude = arrays["com_m"][:, 2]
    assert np.abs(altitude).max() <= 0.05
    assert 1.0 <= summary["cruise"]["mean_forward_speed_m_s"] <= 3.0
    # its power over the 90 whole wingbeats after the first second: the feathering
    # commands ramped and the stroke's modulation rate-limited, the integrator dissipates
    # 3.3 of the servos' 50.7 W/kg (held, the 2026-12-14 cruise lost 34 of 211)
    power = summary["power"]
    assert power["window_s"] == [1.0, 10.0] and power["wingbeats"] == 90
    assert 0 < power["numerical_dissipation_w_kg"] < 0.1 * power["servo_positive_w_kg"]


def test_the_follow_network_replays_its_flight_after_the_swaying_target(tmp_path):
    """Its SOURCE's figures: the whole 3 s in the band, H 0.5090 on its own path."""
    folder = networks.resolve("follow")
    assert "papilio optimize --fast --config studies/tasks/follow.toml" in (
        folder / "SOURCE").read_text()
    out = tmp_path / "follow"
    assert cli.main(["fly", "--weights", "follow", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / runs.SUMMARY).read_text())
    assert summary["task"] == "follow" and summary["terminated"] == "time"
    assert summary["H"] == pytest.approx(0.5090, abs=5e-4)
    assert summary["follow"]["flown_s"] == pytest.approx(3.0)


def test_the_waypoints_network_passes_its_wide_course(tmp_path):
    """Its SOURCE's figures: the run's own course (a climb to 1 m up and back round), all
    4 points by 3.69 s."""
    folder = networks.resolve("waypoints")
    source = (folder / "SOURCE").read_text()
    assert "papilio optimize --fast --config studies/tasks/waypoints_wide.toml" in source
    out = tmp_path / "waypoints"
    assert cli.main(["fly", "--weights", "waypoints", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / runs.SUMMARY).read_text())
    assert summary["task"] == "waypoints" and summary["terminated"] == "course_complete"
    assert summary["course"]["passed"] == 4
    assert summary["course"]["reached_s"][-1] == pytest.approx(3.6905, abs=1e-3)
    assert summary["H"] == pytest.approx(4.5387, abs=1e-3)
    trained = config.load(folder / runs.CONFIG)
    assert trained.task.course_shape == course.WIDE


def test_a_preset_other_than_the_networks_own_is_refused(tmp_path, capsys):
    code = cli.main(["fly", "--preset", "ooe2009", "--weights", "cruise", "--out",
                     str(tmp_path / "x"), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "was trained with preset 'swallowtail', not --preset 'ooe2009'" in err
    assert not (tmp_path / "x").exists()


def test_an_unknown_network_names_the_shipped_ones(tmp_path, capsys):
    code = cli.main(["fly", "--weights", str(tmp_path / "missing"), "--out", str(tmp_path / "x"),
                     "--quiet"])
    assert code == 2
    assert ("or a network shipped with papilio (cruise, cruise_2026_12_14, follow, waypoints)"
            in capsys.readouterr().err)
