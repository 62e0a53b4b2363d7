"""Run folders are held by one process at a time: two real processes, and a killed one."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from papilio.runs import folders as runs

PAPILIO = [sys.executable, "-m", "papilio.cli"]


def _interruptible() -> None:
    """In the child: Ctrl-C's default, whatever this process was given (a shell runs
    a background job with SIGINT ignored, and an ignored signal stays so across exec)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(*args):
    return subprocess.Popen([*PAPILIO, *args, "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_interruptible)


def _wait_for(condition, what, timeout=120):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _second(*args):
    started = time.monotonic()
    result = subprocess.run([*PAPILIO, *args, "--quiet"], capture_output=True, text=True,
                            timeout=120)
    return result, time.monotonic() - started


def _generations(out):
    path = out / runs.LOG
    return len(path.read_text().splitlines()) if path.exists() else 0


def test_a_second_optimize_on_a_folder_in_use_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "opt"
    first = _start("optimize", "--out", str(out), "--particles", "2", "--iterations", "100000",
                   "--duration", "0.02", "--threads", "1")
    try:
        _wait_for(lambda: (out / runs.CHECKPOINT).exists(), "the first generation")
        before = (out / runs.LOG).read_text()
        for args in (["optimize", "--out", str(out)], ["optimize", "--resume", str(out)],
                     ["fly", "--out", str(out), "--overwrite", "--duration", "0.02"]):
            result, _ = _second(*args)
            assert result.returncode == 2, (args, result.stderr)
            assert f"in use by process {first.pid} (" in result.stderr, result.stderr
            assert "optimize --out" in result.stderr  # the holder's command line
        assert first.poll() is None  # the first run goes on, its log its own
        assert (out / runs.LOG).read_text().startswith(before)
    finally:
        first.kill()
        first.wait()
    # killed: its lock file stays behind, naming it, but no longer holds the folder
    assert str(first.pid) in runs.lock_path(out).read_text()
    logged = _generations(out)
    resumed = _start("optimize", "--resume", str(out), "--threads", "1")
    try:
        _wait_for(lambda: _generations(out) > logged + 2 or resumed.poll() is not None,
                  "the resumed run")
        assert resumed.poll() is None, resumed.stderr.read()
    finally:
        resumed.send_signal(signal.SIGINT)
        _, stderr = resumed.communicate(timeout=60)
    assert "--resume" in stderr  # interrupted, with how to go on
    records = [json.loads(line) for line in (out / runs.LOG).read_text().splitlines()]
    assert [r["generation"] for r in records] == list(range(len(records)))


def test_fly_overwrite_waits_for_no_one_and_replaces_nothing_in_use(tmp_path):
    out = tmp_path / "fly"
    config = tmp_path / "long.toml"
    config.write_text("[flight]\nduration_s = 600.0\naltitude_limit_m = 1e5\n")
    first = _start("fly", "--out", str(out), "--config", str(config))
    try:
        _wait_for(lambda: runs.lock_path(out).exists() and runs.lock_path(out).read_text(),
                  "the first flight's lock")
        result, took = _second("fly", "--out", str(out), "--overwrite", "--duration", "0.02")
        assert result.returncode == 2 and f"process {first.pid}" in result.stderr
        assert took < 60  # refused at once, not after the first flight
        assert not out.exists()
    finally:
        first.kill()
        first.wait()
    assert _second("fly", "--out", str(out), "--overwrite", "--duration", "0.02")[0].returncode == 0
    assert not runs.lock_path(out).exists()  # released when the run ends


def test_the_lock_is_released_however_the_block_ends(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with runs.locked(out):
            assert f"process {os.getpid()}" in runs.lock_path(out).read_text()
            raise RuntimeError
    with runs.locked(out):  # free again
        with pytest.raises(runs.RunFolderError, match="in use by process"):
            with runs.locked(tmp_path / "." / "run"):  # the same folder by another name
                pass
