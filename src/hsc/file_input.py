"""Every file hsc is given is checked here before it is read: a regular file of bounded size.

A path may name something that is not a file of data: a folder, a FIFO (``mkfifo``; reading waits
for a writer forever), a character device (``/dev/zero`` and ``/dev/urandom`` never end), a socket.
And a regular file may be far larger than any file of its kind. :func:`read_input` opens the path
without waiting (``O_NONBLOCK``, so a FIFO opens at once), checks what the open descriptor is
(``fstat``: no race between a check and the read), refuses anything but a regular file and any
file above its kind's limit, and reads at most the limit (a file that grows while it is read is
refused too). :func:`check_input` makes the same checks for a file another library reads by its
path (MuJoCo's meshes). Each refusal is the caller's :class:`~hsc.errors.HscError` subclass with
one line naming the file and the reason.

The limits (docs/frames-and-units.md, "Input limits") are far above every file the project ships
(its TOML and URDF files are a few kB): 4 MB for text (TOML, URDF, YAML, study plans), 64 MB for a
URDF's meshes and for CSV tables.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from hsc.errors import HscError

__all__ = ["LIMITS", "MAX_MESH_BYTES", "MAX_TABLE_BYTES", "MAX_TEXT_BYTES", "check_input", "read_input",
           "read_text_input"]

MAX_TEXT_BYTES = 4 * 2**20  # TOML (parameters, layouts, sphere models, --ros2-config), URDF, YAML, plans
MAX_MESH_BYTES = 64 * 2**20  # a URDF's mesh files (STL, OBJ, ...)
MAX_TABLE_BYTES = 64 * 2**20  # CSV tables (questionnaires, imported trials)
LIMITS = {"text": MAX_TEXT_BYTES, "mesh": MAX_MESH_BYTES, "table": MAX_TABLE_BYTES}

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _size(n: int) -> str:
    return f"{n / 2**20:.3g} MB" if n >= 2**20 else f"{n} bytes"


def _refusal(mode: int, size: int, limit: int) -> str | None:
    """Why a file of this ``stat`` mode and size may not be read, or None."""
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
        return f"not a regular file ({kind})"
    if size > limit:
        return f"{size} bytes, more than the {_size(limit)} such a file may have"
    return None


def read_input(path: str | Path, what: str, error: type[HscError], limit: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of the regular file ``path`` of at most ``limit`` bytes, else ``error``:
    ``cannot read <what> <path>: <reason>``."""
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        why = _refusal(info.st_mode, info.st_size, limit)
        if why is not None:
            raise error(f"cannot read {what} {path}: {why}")
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise error(f"cannot read {what} {path}: it grew past {_size(limit)} while read")
        return b"".join(chunks)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def read_text_input(path: str | Path, what: str, error: type[HscError], limit: int = MAX_TEXT_BYTES,
                    encoding: str = "utf-8") -> str:
    """:func:`read_input` decoded (``encoding``; "utf-8-sig" drops a byte-order mark); text that is
    not in that encoding is refused with the byte where it stops being so."""
    data = read_input(path, what, error, limit)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise error(f"cannot read {what} {Path(path)}: not UTF-8 text (byte {exc.start})") from None


def check_input(path: str | Path, what: str, error: type[HscError], limit: int = MAX_TEXT_BYTES) -> Path:
    """``path`` if it is a regular file of at most ``limit`` bytes (for a file another library
    opens by its name), else ``error`` as :func:`read_input` words it."""
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    why = _refusal(info.st_mode, info.st_size, limit)
    if why is not None:
        raise error(f"cannot read {what} {path}: {why}")
    return path
