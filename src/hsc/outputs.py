"""Checking an output folder before anything is written into it (the CLI's ``--out`` and study folders).

:func:`check_out_folder` refuses, with one line naming the path, a folder that cannot be made or
written: a file where the folder (or one of its parents) should be, a parent that does not exist
and cannot be created, or a folder without write permission (or on a read-only file system). It
creates nothing: a refused command leaves no empty folder behind.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from hsc.errors import HscError

__all__ = ["OutputFolderError", "check_out_folder"]


class OutputFolderError(HscError):
    """An output folder cannot be created or written."""


def check_out_folder(path: str | Path, what: str = "--out") -> Path:
    """``path`` if it is, or can become, a writable folder; OutputFolderError otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputFolderError(f"{what} {path} is a file, not a folder")
    existing = path.absolute()
    while not existing.exists():  # the nearest ancestor that exists is where the folder would be made
        existing = existing.parent
    if not existing.is_dir():
        raise OutputFolderError(f"{what} {path}: {existing} is a file, not a folder")
    try:  # a real write: permissions, read-only mounts and quotas all show here (and root is not fooled)
        fd, probe = tempfile.mkstemp(prefix=".hsc-write-check-", dir=existing)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputFolderError(f"{what} {path}: cannot write into {existing}: {exc.strerror or exc}") from None
    return path
