"""The folder the teleop page saves parameter files into, and the rule of what it may write.

The page names a file; the session writes it only

- inside its own folder (default ``params/`` of the folder ``hsc teleop`` was started from), as a
  plain ``NAME.toml`` (no folders, no ``..``, no hidden names, nothing absolute);
- as a new file, or over a file this session itself wrote (same inode as it left it): an
  existing file it did not write (``pyproject.toml`` copied in, another session's file, a symlink)
  is never replaced.

New files are written to a temporary file and hard-linked into place, which fails if the name
appeared meanwhile; the session's own files are replaced by rename. Loading reads a ``NAME.toml``
of the same folder.
"""

from __future__ import annotations

import os
import re
import tempfile
import threading
from pathlib import Path

from hsc.errors import InvalidParameter

__all__ = ["DEFAULT_FOLDER", "ParamFolder"]

DEFAULT_FOLDER = "params"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}\.toml")


class ParamFolder:
    """Parameter files of one teleop session under ``root`` (created at the first save)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).absolute()
        self._written: dict[str, tuple[int, int]] = {}  # name -> (st_dev, st_ino) as this session left it
        self._lock = threading.Lock()

    def path(self, name: object) -> Path:
        """``name`` as typed in the page -> the file in the folder (InvalidParameter if not a plain name)."""
        if not isinstance(name, str) or not name.strip():
            raise InvalidParameter("parameter file name is empty")
        name = name.strip()
        if not _NAME.fullmatch(name) or ".." in name:
            raise InvalidParameter(f"parameter file {name!r}: give a plain NAME.toml (letters, digits, _ . -), "
                                   f"it is written into {self.root}")
        return self.root / name

    def write(self, name: str, text: str) -> Path:
        """Write ``text`` as ``name`` under the rule of the module docstring; returns the path."""
        path = self.path(name)
        with self._lock:
            if self.root.is_symlink() or (self.root.exists() and not self.root.is_dir()):
                raise InvalidParameter(f"{self.root} is not a folder this session may write into")
            self.root.mkdir(parents=True, exist_ok=True)
            own = self._written.get(path.name)
            try:
                st = os.lstat(path)
            except FileNotFoundError:
                st = None
            if st is not None and (own is None or (st.st_dev, st.st_ino) != own):
                raise InvalidParameter(f"{path.name} exists and was not written by this session; "
                                       "choose a new name (files are never overwritten)")
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=self.root)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as f:
                    f.write(text)
                if st is None:
                    try:
                        os.link(tmp, path)  # fails if the name appeared since the check
                    except FileExistsError:
                        raise InvalidParameter(f"{path.name} appeared meanwhile; choose a new name") from None
                    os.unlink(tmp)
                else:
                    os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
            st = os.lstat(path)
            self._written[path.name] = (st.st_dev, st.st_ino)
        return path

    def readable(self, name: str) -> Path:
        """The file ``name`` of the folder, to load (InvalidParameter if not a plain name or a symlink)."""
        path = self.path(name)
        if path.is_symlink():
            raise InvalidParameter(f"{path.name} is a symbolic link; not loaded")
        return path
