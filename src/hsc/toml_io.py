"""Reading the project's TOML files (parameters, layouts) with one-line errors for every bad file.

:func:`read_toml` turns each way a file can be unusable into the caller's :class:`~hsc.errors.HscError`
subclass with the file's name: unreadable (missing, a folder, no permission), not UTF-8 (TOML files
are UTF-8 by the specification), malformed, nested too deeply for the parser (Python's tomllib
recurses per level: a few thousand nested arrays exhaust the stack), not a regular file of at most
4 MB (:func:`hsc.file_input.read_input`: a FIFO or ``/dev/zero`` is refused before it is read), or
holding an integer outside
TOML's 64-bit range (the specification asks readers to refuse those; Python would otherwise keep a
400-digit integer that overflows the first float conversion).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from hsc.errors import HscError
from hsc.file_input import MAX_TEXT_BYTES, read_text_input

__all__ = ["MAX_DEPTH", "parse_toml", "read_toml"]

MAX_DEPTH = 64  # nesting of tables and arrays; the project's files use at most 4
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1


def parse_toml(text: str, where: str, error: type[HscError]) -> dict[str, Any]:
    """Parse TOML text; ``where`` starts the messages, ``error`` is the class raised."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: malformed TOML: {exc}") from None
    except RecursionError:
        raise error(f"{where}: malformed TOML: nested too deeply") from None
    _check(data, where, error, "", 0)
    return data


def read_toml(path: str | Path, what: str, error: type[HscError]) -> dict[str, Any]:
    """Read and parse a UTF-8 TOML file; ``what`` (e.g. "parameter file") starts the messages."""
    path = Path(path)
    text = read_text_input(path, what, error, MAX_TEXT_BYTES)
    return parse_toml(text, f"cannot read {what} {path}", error)


def _check(value: Any, where: str, error: type[HscError], key: str, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise error(f"{where}: malformed TOML: nested more than {MAX_DEPTH} levels at {key or 'the top'}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check(v, where, error, f"{key}.{k}" if key else str(k), depth + 1)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check(v, where, error, f"{key}[{i}]", depth + 1)
    elif isinstance(value, int) and not isinstance(value, bool) and not _INT_MIN <= value <= _INT_MAX:
        raise error(f"{where}: malformed TOML: the integer at {key} is outside the 64-bit range "
                    f"({len(str(abs(value)))} digits)")
