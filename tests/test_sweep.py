"""`papilio sweep` end to end: grids, random points, bad specs, bad points,
resume after a stop and after SIGKILL, the folder lock, plots, Ray."""

import csv
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from papilio import cli
from papilio.config import schema as config
from papilio.config import factory
from papilio.experiments import sweep, sweep_flight, sweep_results, sweep_spec
from papilio.flight.flights import Flights
from papilio.flight.record import DISCARD
from papilio.outputs import plots
from papilio.physics import flapping
from papilio.runs import folders as runs

SHORT = '[base.flight]\nduration_s = 0.05\ndt_s = 1e-4\n'
RESUMED = """[base.flight]
duration_s = 0.1
dt_s = 1e-4
[axes]
"flapping.frequency_hz" = {low = 8.0, high = 12.0, num = 4}
"flight.initial_velocity_m_s[0]" = {values = [0.0, 0.5, 1.0, 1.5]}
"""


def write_spec(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


def fly_config(table):
    """sim_time_s, final x and final pitch of one flight of a config, flown here."""
    run_config = config.from_dict(table)
    butterfly, curve = factory.build(run_config)
    record = Flights(butterfly, curve, run_config.flight, nthread=1).run(
        1, sink=DISCARD)
    return (float(record.sim_time_s[0]), float(record.final_com_m[0, 0]),
            math.degrees(float(record.final_pitch_rad[0])))


def test_grid_end_to_end(tmp_path):
    spec = write_spec(tmp_path, SHORT + """[axes]
"butterfly.hinge_pos_m[0]" = {values = [-0.003, 0.0]}
"flapping.frequency_hz" = {low = 8.0, high = 12.0, num = 2}
""")
    out = tmp_path / "sweep"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--processes", "2", "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {sweep.SPEC, sweep.LOG, sweep.RESULTS,
                                               sweep.TIMING, sweep.SUMMARY, sweep.PLOT}
    assert (out / sweep.SPEC).read_text() == spec.read_text()
    table = rows(out / sweep.RESULTS)
    assert list(table[0]) == sweep_results.columns(sweep_spec.load_spec(spec))
    assert [(r["index"], r["butterfly.hinge_pos_m[0]"], r["flapping.frequency_hz"])
            for r in table] == [("0", "-0.003", "8.0"), ("1", "-0.003", "12.0"),
                                ("2", "0.0", "8.0"), ("3", "0.0", "12.0")]
    for row in table:
        assert row["status"] == "ok" and row["error"] == "" and row["terminated"] == "time"
        point = json.loads(row["config"])
        assert point["butterfly"]["hinge_pos_m"] == [float(row["butterfly.hinge_pos_m[0]"]),
                                                     0.0028, 0.001]
        assert point["flapping"]["frequency_hz"] == float(row["flapping.frequency_hz"])
        # each point is its own model: the same figures as that config flown here
        assert fly_config(point) == (float(row["sim_time_s"]), float(row["final_x_m"]),
                                     float(row["final_pitch_deg"]))
    assert len({row["final_x_m"] for row in table}) == 4
    summary = json.loads((out / sweep.SUMMARY).read_text())
    assert (summary["points"], summary["ok"], summary["errors"]) == (4, 4, 0)
    assert (out / sweep.PLOT).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [r["index"] for r in rows(out / sweep.TIMING)] == ["0", "1", "2", "3"]


def test_invalid_points_are_recorded_and_the_sweep_goes_on(tmp_path):
    spec = write_spec(tmp_path, SHORT + """[axes]
"flapping.downstroke_fraction" = {values = [0.375, 1.5]}
"flapping.frequency_hz" = {values = [10.0, -1.0]}
""")
    out = tmp_path / "sweep"
    summary = sweep.run(sweep_spec.load_spec(spec), out, processes=2)
    assert (summary["ok"], summary["errors"]) == (1, 3)
    table = rows(out / sweep.RESULTS)
    assert [r["status"] for r in table] == ["ok", "error", "error", "error"]
    assert "flapping.frequency_hz must be a number in [0.1, 1000] (Hz), got -1.0" in table[1]["error"]
    assert "flapping.downstroke_fraction must be in (0, 1), got 1.5" in table[2]["error"]
    assert table[1]["sim_time_s"] == "" and json.loads(table[1]["config"])["flapping"][
        "frequency_hz"] == -1.0
    # downstroke 0.375 is the default curve, written at full precision
    keyframes = json.loads(table[0]["config"])["flapping"]["keyframes"]
    assert keyframes.startswith(str(out / sweep_spec.KEYFRAMES))
    curve = flapping.FlappingCurve.from_csv(keyframes, 10.0)
    phase, angle = flapping.stroke_keyframes(0.375, math.radians(-75), math.radians(90))
    np.testing.assert_allclose(curve.phase, phase, rtol=0, atol=1e-15)
    np.testing.assert_allclose(curve.angle_rad, angle, rtol=0, atol=1e-15)
    default = fly_config({"flight": {"duration_s": 0.05, "dt_s": 1e-4}})
    assert float(table[0]["final_x_m"]) == pytest.approx(default[1], abs=1e-7)


@pytest.mark.parametrize("text, message", [
    ('[axes]\n"flapping.speed_hz" = {values = [1.0]}\n',
     "unknown sweep axis 'flapping.speed_hz': [flapping] has the keys frequency_hz, keyframes,"
     " downstroke_fraction"),
    ('[axes]\n"wings.length" = {values = [1.0]}\n', "unknown sweep axis 'wings.length'"),
    ('[axes]\n"flapping.frequency_hz" = {low = 12.0, high = 8.0, num = 3}\n',
     "sweep axis 'flapping.frequency_hz': the range is empty: low = 12.0 > high = 8.0"),
    ('[axes]\n"flapping.frequency_hz" = {low = 8.0, high = 12.0, num = 0}\n',
     "sweep axis 'flapping.frequency_hz': num must be an integer >= 1"),
    ('[axes]\n"flapping.frequency_hz" = {values = []}\n',
     "sweep axis 'flapping.frequency_hz': values must be a list of at least one value"),
    ('[sweep]\nmode = "random"\nsamples = 3\n[axes]\n"flight.initial_pitch_deg" ='
     ' {low = 5.0, high = 5.0}\n', "sweep axis 'flight.initial_pitch_deg': the range is empty"),
    ('[axes]\n"butterfly.hinge_pos_m[3]" = {values = [0.0]}\n',
     "butterfly.hinge_pos_m has 3 entries, so its index is 0 ... 2"),
    ('[axes]\n"butterfly.wing_rings" = {low = 1, high = 4, num = 3}\n',
     "butterfly.wing_rings takes integers"),
    ('[axes]\n', "[axes] is empty"),
    ('[axes]\n"butterfly.hinge_pos_m" = {values = [[0.0, 0.0028, 0.001]]}\n'
     '"butterfly.hinge_pos_m[0]" = {values = [0.0]}\n',
     "sweep axes 'butterfly.hinge_pos_m' and 'butterfly.hinge_pos_m[0]' set the same config"
     " value"),
    ('[sweep]\nmetric = "speed"\n[axes]\n"flapping.frequency_hz" = {values = [9.0]}\n',
     "sweep.metric must be one of: sim_time_s"),
    ('[base.flight]\nduration = 1.0\n[axes]\n"flapping.frequency_hz" = {values = [9.0]}\n',
     "[base]: unknown config key flight.duration"),
])
def test_bad_spec_is_refused_with_nothing_written(tmp_path, capsys, text, message):
    out = tmp_path / "sweep"
    code = cli.main(["sweep", str(write_spec(tmp_path, text)), "--out", str(out), "--quiet"])
    assert code == 2
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not out.exists() and not runs.lock_path(out).exists()


def test_random_points_are_seeded(tmp_path):
    def points(seed):
        spec = sweep_spec.parse_spec({
            "sweep": {"mode": "random", "samples": 50, "seed": seed},
            "axes": {"flight.initial_pitch_deg": {"low": -20.0, "high": 20.0},
                     "butterfly.wing_rings": {"low": 1, "high": 3},
                     "flapping.keyframes": {"values": ["a.csv", "b.csv"]}}})
        return [p.values for p in spec.points(tmp_path)]

    first = points(7)
    assert first == points(7) and first != points(8)
    pitch, rings, keyframes = zip(*first)
    assert all(-20 <= v <= 20 and isinstance(v, float) for v in pitch)
    assert set(rings) == {1, 2, 3} and all(type(v) is int for v in rings)
    assert set(keyframes) == {"a.csv", "b.csv"}


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """RESUMED swept without a stop: its results.csv."""
    tmp_path = tmp_path_factory.mktemp("whole")
    sweep.run(sweep_spec.load_spec(write_spec(tmp_path, RESUMED)), tmp_path / "sweep", processes=2)
    return (tmp_path / "sweep" / sweep.RESULTS).read_text()


def test_resume_after_a_stop_and_a_half_written_line(tmp_path, whole):
    out = tmp_path / "sweep"
    spec = sweep_spec.load_spec(write_spec(tmp_path, RESUMED))
    assert sweep.run(spec, out, processes=2, stop_after=3) is None
    assert not (out / sweep.RESULTS).exists()
    with open(out / sweep.LOG, "a") as log:
        log.write('{"index": 7, "values": [9.3, ')
    assert cli.main(["sweep", "--resume", str(out), "--processes", "2", "--quiet"]) == 0
    assert (out / sweep.RESULTS).read_text() == whole
    lines = (out / sweep.LOG).read_text().splitlines()
    assert sorted(json.loads(line)["index"] for line in lines) == list(range(16))


def test_resume_after_sigkill(tmp_path, whole):
    out = tmp_path / "sweep"
    process = subprocess.Popen(
        [sys.executable, "-m", "papilio.cli", "sweep", str(write_spec(tmp_path, RESUMED)),
         "--out", str(out), "--processes", "2", "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline:
        if (out / sweep.LOG).exists() and len((out / sweep.LOG).read_bytes().splitlines()) >= 3:
            break
        time.sleep(0.005)
    os.killpg(process.pid, signal.SIGKILL)  # the sweep and its workers
    process.wait()
    logged = len((out / sweep.LOG).read_bytes().splitlines())
    assert 3 <= logged < 16 and not (out / sweep.RESULTS).exists(), "killed too late"
    assert cli.main(["sweep", "--resume", str(out), "--processes", "2", "--quiet"]) == 0
    assert (out / sweep.RESULTS).read_text() == whole
    summary = json.loads((out / sweep.SUMMARY).read_text())
    assert summary["points_now"] == 16 - logged


def test_folder_in_use_or_taken_is_refused(tmp_path, capsys):
    spec = str(write_spec(tmp_path, SHORT + '[axes]\n"flapping.frequency_hz" = {values = [9.0]}\n'))
    out = tmp_path / "sweep"
    with runs.locked(out):
        assert cli.main(["sweep", spec, "--out", str(out), "--quiet"]) == 2
        assert "is in use by process" in capsys.readouterr().err
        assert cli.main(["sweep", "--resume", str(out), "--quiet"]) == 2
        assert "is in use by process" in capsys.readouterr().err
    assert not out.exists()
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert cli.main(["sweep", spec, "--out", str(out), "--quiet"]) == 2
    assert "continue it with papilio sweep --resume" in capsys.readouterr().err
    assert cli.main(["sweep", "--resume", str(out), "--quiet"]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    assert cli.main(["sweep", spec, "--resume", str(out), "--quiet"]) == 2
    assert "give no SPEC" in capsys.readouterr().err
    assert {p.name for p in out.iterdir()} == {"mine.txt"}


@pytest.mark.parametrize("axes, points", [
    (["a"], [(1.0,), (0.0,), (2.0,)]),
    (["a", "b"], [(x, y) for x in (0.0, 1.0) for y in ("f.csv", "g.csv")]),
    (["a", "b"], [(0.1, 3.0), (0.7, 1.0), (0.4, 2.5)]),
    (["a", "b", "c"], [(x, y, z) for x in (0, 1) for y in (5.0, 6.0) for z in (0.5, 1.5)]),
])
def test_sweep_plot_layouts(tmp_path, axes, points):
    metric = np.arange(len(points), dtype=float)
    metric[1] = np.nan  # a point whose config was refused
    plots.sweep(axes, points, metric, "sim_time_s", tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ray_executor_matches_local(tmp_path, tmp_path_factory):
    ray = pytest.importorskip("ray")
    spec = write_spec(tmp_path, SHORT + """[axes]
"flapping.frequency_hz" = {values = [9.0, 11.0, -1.0]}
""")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=str(tmp_path_factory.mktemp("ray")),
             log_to_driver=False, configure_logging=False)
    try:
        assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "ray_sweep"),
                         "--executor", "ray", "--quiet"]) == 0
    finally:
        ray.shutdown()
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "local"), "--processes", "2",
                     "--quiet"]) == 0
    assert ((tmp_path / "ray_sweep" / sweep.RESULTS).read_text()
            == (tmp_path / "local" / sweep.RESULTS).read_text())


def test_a_point_flies_the_configured_network_and_fitness():
    table = {"flight": {"duration_s": 0.2, "dt_s": 1e-4},
             "optimize": {"fitness": "cruise"},
             "controller": {"kind": "mlp", "hidden": [4]}}
    weights = np.random.default_rng(3).normal(size=config.from_dict(table).controller.nweight)
    record = sweep_flight.fly_point(sweep_spec.Point(index=0, values=(), table=table), weights)
    assert record["status"] == "ok", record["error"]
    assert 0 <= record["H"] <= 1
    plain = sweep_flight.fly_point(sweep_spec.Point(index=0, values=(), table={
        "flight": {"duration_s": 0.2, "dt_s": 1e-4}}))
    assert record["final_x_m"] != plain["final_x_m"]  # the network flew it


def test_weights_of_another_network_are_refused_before_any_point(tmp_path, capsys):
    run = tmp_path / "mlp"
    run.mkdir()
    (run / "best_weights.json").write_text(json.dumps(
        {"weights": [0.0] * 163, "controller": {"kind": "mlp"}}))
    spec = write_spec(tmp_path, """
[axes]
"flapping.frequency_hz" = {values = [9.0, 10.0]}
""")
    code = cli.main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--weights", str(run),
                     "--quiet"])
    assert code == 2 and "[controller]" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def _cmdline(pid: str) -> bytes:
    try:
        return pathlib.Path(f"/proc/{pid}/cmdline").read_bytes()
    except FileNotFoundError:  # gone between the listing and the read
        return b""


def test_a_worker_killed_midway_stops_the_sweep_with_a_message(tmp_path):
    spec = write_spec(tmp_path, """
[base.flight]
duration_s = 30.0
altitude_limit_m = 1000.0
[axes]
"flapping.frequency_hz" = {values = [9.0, 10.0, 11.0, 12.0]}
""")
    out = tmp_path / "sweep"
    process = subprocess.Popen(
        [sys.executable, "-m", "papilio.cli", "sweep", str(spec), "--out", str(out),
         "--processes", "1", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    children = pathlib.Path(f"/proc/{process.pid}/task/{process.pid}/children")
    deadline = time.time() + 60
    workers = []
    while time.time() < deadline and not workers:
        pids = children.read_text().split() if children.exists() else []
        # A pool worker runs spawn_main; the resource tracker that spawn also starts does
        # not, and a child not yet exec'd still shows this process's command line.
        workers = [pid for pid in pids if b"--multiprocessing-fork" in _cmdline(pid)]
        time.sleep(0.05)
    assert workers, "no worker process started"
    time.sleep(1.0)  # into its first point
    os.kill(int(workers[0]), signal.SIGKILL)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 2, stderr
    assert "worker process died" in stderr and "--resume" in stderr
    assert "Traceback" not in stderr
