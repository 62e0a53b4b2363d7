"""Run folders, written whole or not at all.

A run is written into a hidden staging folder beside its destination and
renamed into place only when every file is complete, so an interrupted or
failed run never leaves a half-written folder under the name the user gave.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import shutil
import tempfile
from typing import Iterator

import numpy as np


class RunFolderError(ValueError):
    """The output folder cannot be used; the message says why and what to do."""


def check_destination(out: pathlib.Path, overwrite: bool) -> None:
    """Raise RunFolderError if out exists and may not be replaced."""
    if out.exists() and not overwrite:
        raise RunFolderError(f"output folder {out} already exists: choose another --out or"
                             " pass --overwrite to replace it")
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"output path {out} exists and is not a folder")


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


@contextlib.contextmanager
def atomic_path(out: pathlib.Path, suffix: str = "") -> Iterator[pathlib.Path]:
    """Yield a temporary path beside out that replaces out when the block succeeds.

    The file appears whole or not at all: on an exception the temporary file is
    removed and out is untouched. suffix keeps an extension writers rely on.
    """
    out = pathlib.Path(out)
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
    """Write text to path atomically (flushed to disk before it replaces path)."""
    with atomic_path(path) as temporary:
        with open(temporary, "w") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())


def write_json(path: pathlib.Path, value: dict) -> None:
    write_text(path, json.dumps(value, indent=2) + "\n")


def write_npz(path: pathlib.Path, arrays: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as file:
        np.savez_compressed(file, **arrays)
