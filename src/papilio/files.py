"""Files that papilio reads: only regular files, each read with a size limit, its
text decoded with a clear error.

Every file a user can name (a config, a data table, a targets file, weights, a
checkpoint, a run folder's files) is read here. A path that is a device, a FIFO,
a socket or a folder is refused by name before a byte is read (a FIFO is opened
without waiting for a writer), and so is a file over its limit: reading stops
one byte past it, so ``/dev/zero`` or a growing file costs no more memory than
the limit. Each reader takes the error type of its caller (``error``), so a
refusal reaches the user as the caller's own error, naming the file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import pathlib
import stat
import tomllib
from typing import Any, BinaryIO, Iterator

TEXT_BYTES = 1 << 20
"""Largest config, sweep spec or summary file, bytes (1 MiB)."""

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def shown(path: str | os.PathLike) -> str:
    """A path as a message shows it: control characters (a NUL byte) escaped."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = text.decode(errors="backslashreplace")
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def kind(mode: int) -> str:
    """What a file of st_mode mode is, as a message says it ('a FIFO (named pipe)')."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "a regular file" if stat.S_ISREG(mode) else "not a regular file"


@contextlib.contextmanager
def open_regular(path: str | os.PathLike, what: str, error: type[Exception] = ValueError,
                 follow: bool = True) -> Iterator[BinaryIO]:
    """The regular file path, opened for reading in binary.

    Raises error naming what and path if path holds a NUL byte, cannot be opened,
    or is not a regular file (a folder, FIFO, device or socket); a FIFO is opened
    without blocking, so it is refused at once. With follow False, a path whose
    last part is a symlink is refused too.
    """
    if "\0" in os.fsdecode(path):
        raise error(f"{what} {shown(path)} holds a NUL byte: give a path without one")
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= os.O_NOFOLLOW
    try:
        handle = os.open(path, flags)
    except OSError as failure:
        if not follow and failure.errno == errno.ELOOP:
            raise error(f"{what} {shown(path)} is a symlink: give the file itself") from None
        raise error(f"cannot read {what} {shown(path)}: {failure.strerror}") from None
    try:
        mode = os.fstat(handle).st_mode
        if not stat.S_ISREG(mode):
            raise error(f"{what} {shown(path)} is {kind(mode)}, not a regular file: give a"
                        " file")
        os.set_blocking(handle, True)
        file = os.fdopen(handle, "rb")
    except BaseException:
        os.close(handle)
        raise
    with file:
        yield file


def read_bytes(path: str | os.PathLike, limit: int, what: str,
               error: type[Exception] = ValueError, follow: bool = True) -> bytes:
    """The bytes of regular file path, at most limit of them; raises error naming
    what and path otherwise (see open_regular)."""
    with open_regular(path, what, error, follow) as file:
        try:
            data = file.read(limit + 1)
        except OSError as failure:
            raise error(f"cannot read {what} {shown(path)}: {failure.strerror}") from None
    if len(data) > limit:
        raise error(f"{what} {shown(path)} is larger than {limit:,} bytes, the most papilio"
                    " reads of it")
    return data


def decode(data: bytes, what: str, path: str | os.PathLike,
           error: type[Exception] = ValueError) -> str:
    """data as UTF-8 text; raises error naming the first byte that is not."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as failure:
        raise error(f"{what} {shown(path)} is not UTF-8 text: byte"
                    f" 0x{data[failure.start]:02x} at offset {failure.start}") from None


def read_text(path: str | os.PathLike, limit: int, what: str,
              error: type[Exception] = ValueError) -> str:
    """The UTF-8 text of regular file path, at most limit bytes (read_bytes, decode)."""
    return decode(read_bytes(path, limit, what, error), what, path, error)


def read_toml(path: str | os.PathLike, what: str, error: type[Exception] = ValueError,
              limit: int = TEXT_BYTES) -> dict[str, Any]:
    """The TOML table of a file (read_text); raises error if it is not TOML."""
    return parse_toml(read_text(path, limit, what, error), f"{what} {shown(path)}", error)


def parse_toml(text: str, what: str, error: type[Exception] = ValueError) -> dict[str, Any]:
    """The TOML table of text; raises error naming what if it is not TOML (nesting too
    deep for the parser, or an integer of more digits than Python converts, included)."""
    try:
        return tomllib.loads(text)
    except ValueError as failure:  # tomllib.TOMLDecodeError, or an integer too long
        raise error(f"{what} is not valid TOML: {failure}") from None
    except RecursionError:
        raise error(f"{what} is not valid TOML: its arrays or tables nest too deep") from None


def parse_json(text: str | bytes, what: str, error: type[Exception] = ValueError) -> Any:
    """The JSON value of text; raises error naming what if it is not JSON (not UTF-8,
    nesting too deep, an integer of more digits than Python converts)."""
    try:
        return json.loads(text)
    except UnicodeDecodeError:
        raise error(f"{what} is not UTF-8 text") from None
    except RecursionError:
        raise error(f"{what} is not valid JSON: its arrays or objects nest too deep") from None
    except ValueError as failure:  # json.JSONDecodeError, or an integer too long
        raise error(f"{what} is not valid JSON: {failure}") from None


def read_json(path: str | os.PathLike, limit: int, what: str,
              error: type[Exception] = ValueError) -> Any:
    """The JSON value of a file of at most limit bytes (read_bytes, parse_json)."""
    data = read_bytes(path, limit, what, error)
    return parse_json(decode(data, what, path, error), f"{what} {shown(path)}", error)


def exists(path: str | os.PathLike) -> bool:
    """Whether anything is at path (a NUL byte in it: no)."""
    try:
        return pathlib.Path(path).exists()
    except (OSError, ValueError):
        return False
