"""Reading a user's input file with a type check and a size limit.

Only regular files are read: a device (``/dev/zero``, ``/dev/urandom``), a FIFO or a socket
never ends or blocks the reader, so it is refused before a byte is read, and so is a file
larger than the limit of its kind. Every refusal is one ``InputError`` naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from lcgp_gtsam.errors import InputError

__all__ = ["MAX_DATA_BYTES", "MAX_TEXT_BYTES", "check_input_file", "read_input_text"]

#: Largest scenario, grid or other YAML/JSON text file read (bytes).
MAX_TEXT_BYTES = 64 * 1024**2
#: Largest data file read (a CSV table, a ``.pyfg`` or a data set's text file; bytes).
MAX_DATA_BYTES = 2 * 1024**3

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def _refuse_kind(mode: int, source: str) -> None:
    if stat.S_ISREG(mode):
        return
    kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
    raise InputError(source, f"is {kind}, expected a regular file")


def _refuse_size(size: int, limit: int, source: str) -> None:
    if size > limit:
        raise InputError(
            source, f"is {size:,} bytes, larger than the limit of {limit:,} bytes for this input"
        )


def check_input_file(
    path: str | Path, *, limit: int = MAX_DATA_BYTES, source: str | None = None
) -> Path:
    """``path`` as a Path if it names a regular file of at most ``limit`` bytes (symbolic links
    followed); else ``InputError(source or path, ...)``: no such file, not a regular file
    (a directory, a device, a FIFO, a socket) or too large."""
    src = str(path) if source is None else source
    p = Path(path)
    try:
        info = p.stat()
    except FileNotFoundError:
        raise InputError(src, "no such file") from None
    except OSError as exc:
        raise InputError(src, f"cannot be read ({exc.__class__.__name__})") from None
    _refuse_kind(info.st_mode, src)
    _refuse_size(info.st_size, limit, src)
    return p


def read_input_text(
    path: str | Path, *, limit: int = MAX_TEXT_BYTES, source: str | None = None
) -> str:
    """The UTF-8 text of the regular file ``path`` (:func:`check_input_file`), read at most
    ``limit`` bytes (a file that grows past it while read is refused too). The file is opened
    without blocking and checked again once open, so a FIFO put in its place is never waited
    on."""
    src = str(path) if source is None else source
    check_input_file(path, limit=limit, source=src)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise InputError(src, f"cannot be read ({exc.__class__.__name__})") from None
    with os.fdopen(fd, "rb") as fh:
        _refuse_kind(os.fstat(fh.fileno()).st_mode, src)
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise InputError(src, f"cannot be read ({exc.__class__.__name__})") from None
    _refuse_size(len(data), limit, src)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(src, f"is not UTF-8 text (byte {exc.start})") from None
