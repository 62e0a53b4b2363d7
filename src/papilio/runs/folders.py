"""Run folders, written whole or not at all, by one process at a time.

A run is written into a hidden staging folder beside its destination and
renamed into place only when every file is complete, so an interrupted or
failed run never leaves a half-written folder under the name the user gave.
A process writing a run folder holds its lock (``locked``), so a second one
is refused at once instead of mixing its output in.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import pathlib
import shutil
import sys
import tempfile
import time
from typing import Iterator

import numpy as np

from papilio import files


# The files of a run folder (papilio fly, papilio optimize)
CONFIG = "config.toml"
"""The run's whole config, as TOML; a run replays from it."""
SUMMARY = "summary.json"
TRAJECTORY = "trajectory.npz"
"""The recorded samples of the run's flight (papilio.flight.trajectory)."""
FLY_PLOTS = ("track.png", "flapping.png", "pitch.png")
LOG = "generations.jsonl"
"""An optimisation's log, one JSON line a generation."""
CHECKPOINT = "checkpoint.json"
WEIGHTS = "best_weights.json"
START_WEIGHTS = "start_weights.json"
"""The weights a run's first generation was centred on (optimize(start=...))."""
OPTIMIZE_PLOTS = ("fitness.png", "feathering.png", "track.png", "pitch.png")


class RunFolderError(ValueError):
    """The output folder cannot be used; the message says why and what to do."""


def check_name(out: pathlib.Path, what: str = "--out") -> None:
    """Raise RunFolderError if out holds a NUL byte, which no file system takes."""
    if "\0" in os.fsdecode(out):
        raise RunFolderError(f"{what} {files.shown(out)} holds a NUL byte: give a path"
                             " without one")


def check_destination(out: pathlib.Path, overwrite: bool) -> None:
    """Raise RunFolderError if out exists and may not be replaced."""
    check_name(out)
    if out.exists() and not overwrite:
        raise RunFolderError(f"output folder {out} already exists: choose another --out or"
                             " pass --overwrite to replace it")
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"output path {out} exists and is not a folder")


def lock_path(out: pathlib.Path) -> pathlib.Path:
    """The lock file of run folder out: a hidden file beside it (the folder
    itself may be replaced while it is held)."""
    out = pathlib.Path(os.path.realpath(out))
    return out.parent / f".{out.name}.lock"


@contextlib.contextmanager
def locked(out: pathlib.Path) -> Iterator[None]:
    """Hold run folder out for this process while the block runs.

    The lock is an advisory flock on lock_path(out), which the kernel releases
    when the process ends however it ends, so a killed run never blocks a later
    one. The file names its holder (process id, command line, start time) for
    the message a second process gets.

    Raises:
      RunFolderError: another process holds out.
    """
    check_name(out)
    path = lock_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        handle = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(handle, 4096).decode(errors="replace").strip()
            os.close(handle)
            raise RunFolderError(
                f"run folder {out} is in use by {holder or 'another process'}: wait for it to"
                " end or stop it, then try again") from None
        try:  # the last holder may have removed the file between our open and flock
            if os.path.samestat(os.fstat(handle), os.stat(path)):
                break
        except FileNotFoundError:
            pass
        os.close(handle)
    program = pathlib.Path(sys.argv[0]).name
    command = " ".join(["papilio" if program == "cli.py" else program, *sys.argv[1:]])
    os.ftruncate(handle, 0)
    os.write(handle, (f"process {os.getpid()} ({command}), since"
                      f" {time.strftime('%Y-%m-%d %H:%M:%S')}\n").encode())
    try:
        yield
    finally:
        os.unlink(path)  # while still held, so no one else can be holding this file
        os.close(handle)


@contextlib.contextmanager
def staged(out: pathlib.Path, overwrite: bool = False) -> Iterator[pathlib.Path]:
    """Yield a staging folder that becomes out when the block succeeds.

    On an exception the staging folder is removed and out is untouched.
    """
    out = pathlib.Path(out)
    check_destination(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)  # mkdtemp's 0700 would stay on the run folder
    try:
        yield stage
        if out.exists():
            old = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            out.rename(old / out.name)
            try:
                stage.rename(out)
            except OSError:
                (old / out.name).rename(out)  # put the old run back
                raise
            shutil.rmtree(old)
        else:
            stage.rename(out)
    finally:
        if stage.exists():
            shutil.rmtree(stage)


def check_file_destination(out: pathlib.Path, what: str = "--out",
                           example: str = "the file") -> None:
    """Raise RunFolderError unless out may become a file: nothing there yet, or a
    regular file to replace (not a folder, a device, a FIFO), under a folder or a path
    a folder can be made at. example names a file for the message ('flight.mp4')."""
    out = pathlib.Path(out)
    check_name(out, what)
    if out.is_dir():
        raise RunFolderError(f"{what} {out} is a folder: give the file's name in it, e.g."
                             f" {out / example}")
    if out.exists() and not out.is_file():
        raise RunFolderError(f"{what} {out} exists and is not a regular file")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise RunFolderError(f"{what} {out}: {parent} is not a folder")


@contextlib.contextmanager
def atomic_path(out: pathlib.Path, suffix: str = "") -> Iterator[pathlib.Path]:
    """Yield a temporary path beside out that replaces out when the block succeeds.

    The file appears whole or not at all: on an exception the temporary file is
    removed and out is untouched. suffix keeps an extension writers rely on.
    Raises RunFolderError before anything is written where out cannot be a file
    (check_file_destination).
    """
    out = pathlib.Path(out)
    check_file_destination(out, "the destination")
    out.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=suffix, dir=out.parent)
    os.close(handle)
    temporary = pathlib.Path(name)
    try:
        yield temporary
        os.chmod(temporary, 0o644)
        os.replace(temporary, out)
    finally:
        if temporary.exists():
            temporary.unlink()


def write_text(path: pathlib.Path, text: str) -> None:
    """Write text to path atomically (write_bytes, UTF-8)."""
    write_bytes(path, text.encode())


def write_bytes(path: pathlib.Path, data: bytes) -> None:
    """Write data to path atomically (flushed to disk before it replaces path)."""
    with atomic_path(path) as temporary:
        with open(temporary, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())


def write_json(path: pathlib.Path, value: dict) -> None:
    """Write value to path as JSON, atomically (write_text)."""
    write_text(path, json.dumps(value, indent=2) + "\n")


def write_npz(path: pathlib.Path, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays to path as a compressed .npz, atomically (flushed to disk before it
    replaces path)."""
    with atomic_path(path, suffix=".npz") as temporary:
        with open(temporary, "wb") as file:
            np.savez_compressed(file, **arrays)
            file.flush()
            os.fsync(file.fileno())
