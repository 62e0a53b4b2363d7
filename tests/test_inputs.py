"""Hostile input, refused cleanly: every file read only if regular and within its limit,
every number checked before use, text decoded with a clear error, and each refusal one
line with exit status 2 that leaves nothing under --out."""

import importlib
import inspect
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import papilio
from papilio import cli, files
from papilio.cli import app
from papilio.config import schema as config
from papilio.experiments import executors, optimization
from papilio.runs import folders as runs

HUGE = "1" + "0" * 400  # an integer no float holds
SHORT = ["--duration", "0.05", "--quiet"]


def refused(capsys, argv, *words, out=None):
    """Run the CLI; check it refused with one line naming words, and wrote no out."""
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("papilio: error: "), captured.err
    for word in words:
        assert word in lines[0], lines[0]
    assert "Traceback" not in captured.out
    if out is not None:
        assert not pathlib.Path(out).exists()
    return lines[0]


def write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize("toml, words", [
    (f"[butterfly]\nbody_mass_kg = {HUGE}\n", ["butterfly.body_mass_kg", "finite number"]),
    (f"[flight]\ninitial_velocity_m_s = [{HUGE}, 0, 0]\n", ["flight.initial_velocity_m_s"]),
    (f"[flight]\ninitial_pitch_deg = {HUGE}\n", ["flight.initial_pitch_deg"]),
    (f"[butterfly]\nwing_rings = {HUGE}\n", ["butterfly.wing_rings", "characters"]),
    ("[flight]\nduration_s = 1e308\n", ["flight.duration_s", "86400"]),
    ("[flight]\nrecord_dt_s = 1e308\n", ["flight.record_dt_s"]),
    ("[flight]\ncontrol_dt_s = 1e308\n", ["flight.control_dt_s"]),
    ("[servo]\nnatural_frequency_rad_s = 1e308\n", ["servo.natural_frequency_rad_s"]),
    ("[servo]\ndamping_ratio = 1e308\n", ["servo.damping_ratio"]),
    ("[flapping]\nfrequency_hz = 1e-6\n", ["flapping.frequency_hz"]),
    ("[flapping]\nkeyframes = \"a\\u0000b.csv\"\n", ["flapping.keyframes", "NUL byte"]),
    ("[butterfly]\nplanform = \"x\\u0000\"\n", ["NUL byte"]),
    ("[butterfly]\nwing_length_m = 1e6\n", ["butterfly.wing_length_m"]),
    ("[butterfly]\nwing_length_m = 1e-4\n", ["MuJoCo cannot compile the butterfly"]),
    ("[butterfly]\nbody_mass_kg = 1e-30\n", ["butterfly.body_mass_kg"]),
    ("[search]\nvelocity_clamp = 1e308\n", ["search.velocity_clamp"]),
    ("[search]\ninit_range = 1e308\n", ["search.init_range"]),
    ("[search]\nsigma0 = 1e308\n", ["search.sigma0"]),
    ("[search]\nsigma0 = 5e-324\n", ["search.sigma0"]),
    ("[task]\nname = \"waypoints\"\ntargets_m = [[0.5, 0.0, 0.0]]\ntraining_courses = 100000\n",
     ["task.training_courses", "[0, 10000]"]),
    ("[controller]\nkind = \"mlp\"\nhidden = [1024, 1024]\n", ["controller.hidden",
                                                              "weights"]),
    ("[flight]\nduration_s = [[[[[[[[1]]]]]]]]\n", ["flight.duration_s"]),
    ("a = " + "[" * 5000 + "]" * 5000 + "\n", ["not valid TOML"]),
    ("[butterfly]\nwing_rings = " + "1" * 5000 + "\n", ["not valid TOML", "digits"]),
])
@pytest.mark.parametrize("command", ["fly", "optimize"])
def test_a_config_out_of_range_is_refused_before_anything_is_written(
        tmp_path, capsys, toml, words, command):
    path = write(tmp_path / "bad.toml", toml)
    out = tmp_path / "out"
    refused(capsys, [command, "--config", str(path), "--out", str(out), *SHORT], *words,
            out=out)


def test_a_nul_byte_in_an_output_path_is_refused(tmp_path, capsys):
    out = str(tmp_path / "a\0b")
    for argv in (["fly", "--out", out, "--quiet"], ["optimize", "--out", out, "--quiet"],
                 ["model", "--out", out], ["sweep", "--resume", out, "--quiet"]):
        refused(capsys, argv, "NUL byte")
    assert list(tmp_path.iterdir()) == []


def test_a_setting_of_too_many_digits_is_refused(tmp_path, capsys):
    refused(capsys, ["fly", "--set", "butterfly.wing_rings=" + "1" * 5000, "--out",
                     str(tmp_path / "o")], "--set", "butterfly.wing_rings must be",
            out=tmp_path / "o")


def test_a_huge_duration_or_sample_interval_from_the_command_line_is_refused(tmp_path,
                                                                               capsys):
    for option in ("--duration", "--record-dt"):
        refused(capsys, ["fly", option, "1e308", "--out", str(tmp_path / "o"), "--quiet"],
                option.lstrip("-").replace("-", "_"), out=tmp_path / "o")


def test_text_that_is_not_utf8_is_refused_by_name(tmp_path, capsys):
    config_path = tmp_path / "bad.toml"
    config_path.write_bytes(b"\xff\xfe[flight]\n")
    refused(capsys, ["fly", "--config", str(config_path), "--out", str(tmp_path / "o")],
            "not UTF-8", "0xff", out=tmp_path / "o")
    targets = tmp_path / "course.csv"
    targets.write_bytes(b"0.5,0,0\n\xe9,1,1\n")
    refused(capsys, ["optimize", "--task", "waypoints", "--targets", str(targets), "--out",
                     str(tmp_path / "o"), "--quiet"], "course.csv", "not UTF-8",
            out=tmp_path / "o")


def test_a_targets_file_that_breaks_the_csv_reader_is_refused(tmp_path, capsys):
    targets = tmp_path / "course.csv"
    targets.write_text("0.5,0,0\n" + "1" * 200_000 + ",0,0\n")  # a field over 128 KiB
    refused(capsys, ["fly", "--task", "waypoints", "--targets", str(targets), "--out",
                     str(tmp_path / "o"), "--quiet"], "course.csv", out=tmp_path / "o")
    targets.write_text("0.5,0,0\n1,\0,0\n")
    refused(capsys, ["fly", "--task", "waypoints", "--targets", str(targets), "--out",
                     str(tmp_path / "o"), "--quiet"], "course.csv", out=tmp_path / "o")


def test_a_targets_file_may_open_with_comments_before_its_header(tmp_path):
    from papilio.flight import course
    targets = write(tmp_path / "course.csv", "# a course\n\nx, y, z\n0.5,0,0\n# more\n1,0,0\n")
    assert course.load(targets) == ((0.5, 0.0, 0.0), (1.0, 0.0, 0.0))


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
@pytest.mark.parametrize("key", ["butterfly.planform", "butterfly.body_profile",
                                 "flapping.keyframes"])
def test_a_device_as_a_data_table_is_refused_at_once(tmp_path, capsys, device, key):
    start = time.monotonic()
    refused(capsys, ["fly", "--set", f"{key}={device}", "--out", str(tmp_path / "o"),
                     "--quiet"], device, "character device", out=tmp_path / "o")
    assert time.monotonic() - start < 10


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    start = time.monotonic()
    refused(capsys, ["fly", "--config", str(fifo), "--out", str(tmp_path / "o")], "FIFO")
    refused(capsys, ["fly", "--set", f"flapping.keyframes={fifo}", "--out",
                     str(tmp_path / "o")], "FIFO")
    refused(capsys, ["fly", "--task", "waypoints", "--targets", str(fifo), "--out",
                     str(tmp_path / "o")], "FIFO")
    assert time.monotonic() - start < 10


def test_a_file_over_its_limit_is_read_no_further(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as file:
        file.truncate(files.TEXT_BYTES + 10)  # sparse: no disk taken
    with pytest.raises(config.ConfigError, match="larger than 1,048,576 bytes"):
        config.load(big)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished two-generation PSO run folder."""
    folder = tmp_path_factory.mktemp("trained")
    cfg = write(folder / "small.toml", "[flight]\nduration_s = 0.05\n[search]\nparticles = 3\n"
                                       "iterations = 2\n")
    out = folder / "run"
    assert cli.main(["optimize", "--config", str(cfg), "--out", str(out), "--quiet",
                     "--threads", "1"]) == 0
    return out


def weights_folder(tmp_path, weights):
    folder = tmp_path / "weights"
    folder.mkdir(exist_ok=True)
    (folder / runs.WEIGHTS).write_text(weights)
    return folder


@pytest.mark.parametrize("text, words", [
    ('{"weights": [' + HUGE + "]}", ["not a list of numbers"]),
    ('{"weights": [' + ", ".join(["1e300"] * 25) + "]}", ["beyond"]),
    ('{"weights": [NaN]}', ["non-finite"]),
    ('{"weights": ' + "[" * 100000 + "]" * 100000 + "}", ["nest too deep"]),
    ('{"weights": [0.5], "controller": 3}', ["controller cannot be read"]),
    ("[1, 2]", ["no weights"]),
])
def test_corrupt_weights_are_refused(tmp_path, capsys, text, words):
    folder = weights_folder(tmp_path, text)
    refused(capsys, ["fly", "--weights", str(folder), "--out", str(tmp_path / "o")], *words,
            out=tmp_path / "o")


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_a_device_as_weights_or_checkpoint_is_refused(tmp_path, capsys, trained, device):
    import shutil
    folder = tmp_path / "weights"
    folder.mkdir()
    (folder / runs.WEIGHTS).symlink_to(device)
    refused(capsys, ["fly", "--weights", str(folder), "--out", str(tmp_path / "o")],
            "character device", out=tmp_path / "o")
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    (run / runs.CHECKPOINT).unlink()
    (run / runs.CHECKPOINT).symlink_to(device)
    refused(capsys, ["optimize", "--resume", str(run), "--quiet"], "character device")
    (run / runs.CHECKPOINT).unlink()
    shutil.copy(trained / runs.CHECKPOINT, run / runs.CHECKPOINT)
    (run / runs.LOG).unlink()
    (run / runs.LOG).symlink_to(device)
    refused(capsys, ["optimize", "--resume", str(run), "--quiet"], "character device")


def _damaged(trained, tmp_path, change):
    import shutil
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    checkpoint = json.loads((run / runs.CHECKPOINT).read_text())
    change(checkpoint)
    (run / runs.CHECKPOINT).write_text(json.dumps(checkpoint))
    return run


@pytest.mark.parametrize("change, words", [
    (lambda c: c["optimizer"].update(position=c["optimizer"]["position"][:-1]),
     ["optimizer.position has shape (2, 25)", "(3, 25)"]),
    (lambda c: c["optimizer"].update(velocity=[[0.0] * 24] * 3),
     ["optimizer.velocity has shape (3, 24)"]),
    (lambda c: c["optimizer"].update(best_fitness=float("nan")), ["optimizer.best_fitness"]),
    (lambda c: c["optimizer"].update(best_position=[float("inf")] * 25),
     ["optimizer.best_position", "not finite"]),
    (lambda c: c["optimizer"].update(params={}), ["optimizer.params", "[search]"]),
    (lambda c: c["optimizer"].update(rng={"bit_generator": "MT19937"}), ["optimizer.rng"]),
    (lambda c: c["optimizer"].update(generation=7), ["optimizer.generation"]),
    (lambda c: c["optimizer"].update(optimizer="cmaes", pickle="bm90IGEgcGlja2xl"),
     ["optimizer.pickle"]),
    (lambda c: c.update(wall_s=int(HUGE)), ["wall_s"]),
    (lambda c: c.update(generation=1), ["generation"]),
    (lambda c: c.update(config_toml=3), ["another configuration"]),
    (lambda c: c.pop("optimizer"), ["generation and optimizer"]),
    (lambda c: c["optimizer"].update(optimizer=[]), ["unknown optimizer []"]),
])
def test_a_damaged_checkpoint_is_refused_naming_what_is_wrong(tmp_path, capsys, trained,
                                                              change, words):
    run = _damaged(trained, tmp_path, change)
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    message = refused(capsys, ["optimize", "--resume", str(run), "--quiet"], "corrupt"
                      if "another configuration" not in words else "", *words)
    assert "cannot be resumed" in message or "another configuration" in message
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before


def test_a_log_that_is_not_utf8_or_not_generations_is_refused(tmp_path, capsys, trained):
    import shutil
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    lines = (run / runs.LOG).read_bytes().splitlines(keepends=True)
    (run / runs.LOG).write_bytes(b"\xff" + lines[0][1:] + lines[1])
    refused(capsys, ["optimize", "--resume", str(run), "--quiet"], "damaged")
    record = json.loads(lines[0])
    record["fitness"] = record["fitness"][:1]
    (run / runs.LOG).write_bytes(json.dumps(record).encode() + b"\n" + lines[1])
    refused(capsys, ["optimize", "--resume", str(run), "--quiet"], "line 1", "fitness")


def test_a_resume_rewrites_a_finished_run_whole_or_not_at_all(tmp_path, trained,
                                                              monkeypatch):
    """Killed while rewriting its outputs, a resumed finished run keeps every file whole:
    each is written beside its place and renamed over it."""
    import shutil
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    before = {p.name: p.read_bytes() for p in run.iterdir()}

    def fail(*args, **kwargs):
        raise KeyboardInterrupt  # as a kill midway through the archive would stop it

    monkeypatch.setattr(np, "savez_compressed", fail)
    run_config = config.load(run / runs.CONFIG)
    with pytest.raises(KeyboardInterrupt):
        optimization.optimize(run_config, run, resume=True,
                              executor=executors.LocalExecutor(1))
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # no temporary left


def test_a_plot_that_fails_midway_leaves_the_old_one(tmp_path, monkeypatch):
    import matplotlib.figure
    from papilio.outputs import plots
    path = tmp_path / "fitness.png"
    plots.fitness_history([{"fitness": [1.0, 2.0], "best_fitness": 2.0}], path)
    old = path.read_bytes()

    def half(self, target, **kwargs):
        pathlib.Path(target).write_bytes(b"\x89PNG half")
        raise OSError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half)
    with pytest.raises(OSError):
        plots.fitness_history([{"fitness": [1.0, 3.0], "best_fitness": 3.0}], path)
    assert path.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == [path.name]


def test_mujoco_warnings_go_into_the_run_not_onto_stdout(tmp_path):
    """A flight that blows up ends as a numerical failure; MuJoCo's warning is in the
    run's summary and mujoco.log, not on stdout nor in the working directory."""
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "papilio.cli", "fly", "--set",
         "servo.natural_frequency_rad_s=1e6", "--duration", "0.05", "--out", str(out),
         "--quiet"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "WARNING" not in result.stdout and result.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no MUJOCO_LOG.TXT
    summary = json.loads((out / runs.SUMMARY).read_text())
    assert summary["terminated"] == "numerical_failure"
    assert summary["mujoco_warnings"][0].startswith("WARNING: Nan, Inf or huge value")
    assert "Nan, Inf or huge value" in (out / "mujoco.log").read_text()


def test_an_optimisation_keeps_mujoco_warnings_in_its_run(tmp_path, capfd):
    cfg = write(tmp_path / "blow.toml", "[flight]\nduration_s = 0.02\n[servo]\n"
                                        "natural_frequency_rad_s = 1e6\n[search]\n"
                                        "particles = 2\niterations = 1\n")
    out = tmp_path / "run"
    assert cli.main(["optimize", "--config", str(cfg), "--out", str(out), "--quiet",
                     "--threads", "1"]) == 0
    captured = capfd.readouterr()
    assert "WARNING" not in captured.out + captured.err
    summary = json.loads((out / runs.SUMMARY).read_text())
    assert summary["mujoco_warnings"] and (out / "mujoco.log").is_file()


def test_every_error_the_library_raises_reaches_the_user_as_one_line():
    """Each exception class papilio defines (but the gymnasium environments', which the
    command never builds) is one the command reports as a message with exit status 2."""
    found = []
    package = pathlib.Path(papilio.__file__).parent
    for path in sorted(package.rglob("*.py")):
        name = ".".join(("papilio", *path.relative_to(package).with_suffix("").parts))
        name = name.removesuffix(".__init__")
        if (name == "papilio.env" or name.startswith("papilio.env.")
                or name in ("papilio.outputs.blender", "papilio.cli.__main__")):
            continue
        loaded = importlib.import_module(name)
        for _, cls in inspect.getmembers(loaded, inspect.isclass):
            if issubclass(cls, Exception) and cls.__module__ == name:
                found.append(cls)
    assert len(found) > 20
    missing = [f"{cls.__module__}.{cls.__name__}" for cls in found
               if not issubclass(cls, app.ERRORS)]
    assert missing == []


def test_ctrl_c_while_sweep_workers_start_prints_no_worker_traceback(tmp_path):
    spec = write(tmp_path / "spec.toml", '[base.flight]\nduration_s = 0.3\ndt_s = 1e-4\n'
                 '[axes]\n"flapping.frequency_hz" = {low = 8.0, high = 12.0, num = 8}\n')
    process = subprocess.Popen(
        [sys.executable, "-m", "papilio.cli", "sweep", str(spec), "--out",
         str(tmp_path / "sweep"), "--processes", "2", "--quiet"], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))

    def starting_workers():
        count = 0
        for entry in pathlib.Path("/proc").iterdir():
            try:
                status = (entry / "status").read_text()
                command = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            count += f"PPid:\t{process.pid}\n" in status and b"spawn_main" in command
        return count

    deadline = time.monotonic() + 120
    while not starting_workers() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)  # the workers import papilio now
    os.killpg(process.pid, signal.SIGINT)  # as Ctrl-C in a terminal: every process
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().splitlines() == [
        f"papilio: interrupted; continue with: papilio sweep --resume {tmp_path / 'sweep'}"]
