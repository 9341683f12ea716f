"""Named parameter sets: package data files ``hsc/data/params/<name>.toml`` (docs/parameters.md,
"Parameter sets").

A set is an ordinary parameter file (it may be partial: what it omits keeps its dataclass default).
Every subcommand starts from :data:`DEFAULT_SET` ("study") and takes ``--params NAME_OR_FILE``:
:func:`resolve_params` turns that into the parameters and the label the subcommand prints and
writes into metrics.json (``param_set``): the set's name, or the file's path as given.
"""

from __future__ import annotations

import functools
from pathlib import Path

from hsc.errors import InvalidParameter
from hsc.params import SystemParams

__all__ = ["CUSTOM_LABEL", "DEFAULT_SET", "load_parameter_set", "parameter_set_label", "parameter_set_names",
           "parameter_set_path", "resolve_params"]

DEFAULT_SET = "study"  # the default of every subcommand (hsc cost, trial, study, teleop, run, sim-*)
CUSTOM_LABEL = "custom"  # the label of parameters that are no named set and came from no file
_SET_DIR = Path(__file__).parent / "data" / "params"


def parameter_set_names() -> tuple[str, ...]:
    """The names of the shipped sets, sorted ("defaults", "study", ...)."""
    return tuple(sorted(p.stem for p in _SET_DIR.glob("*.toml")))


def parameter_set_path(name: str) -> Path:
    """The data file of set ``name`` (InvalidParameter listing the names if there is none)."""
    names = parameter_set_names()
    if not isinstance(name, str) or name not in names:
        raise InvalidParameter(f"unknown parameter set {name!r}; the sets are: {', '.join(names)}")
    return _SET_DIR / f"{name}.toml"


@functools.cache
def load_parameter_set(name: str) -> SystemParams:
    """The parameters of the shipped set ``name`` (read once; SystemParams is frozen)."""
    return SystemParams.load(parameter_set_path(name))


def parameter_set_label(params: SystemParams) -> str:
    """The name of the shipped set equal to ``params`` (the default set first), else ``"custom"``."""
    for name in (DEFAULT_SET, *parameter_set_names()):
        if params == load_parameter_set(name):
            return name
    return CUSTOM_LABEL


def _is_set_name(text: str) -> bool:
    """A bare word (no folder, no ``.toml``) names a set; anything else is a file path."""
    return "/" not in text and "\\" not in text and not text.endswith(".toml")


def resolve_params(spec: str | Path | None) -> tuple[SystemParams, str]:
    """``--params`` -> (parameters, label). None: the default set; a bare word: that set (a file
    named like a set is read when written with a folder, ``./study``); else a parameter file,
    labelled with its path as given. InvalidParameter (one line) for an unknown name or file."""
    if spec is None:
        return load_parameter_set(DEFAULT_SET), DEFAULT_SET
    text = str(spec)
    if not text.strip():
        raise InvalidParameter("--params must be a parameter set name or a TOML file, got an empty string")
    if isinstance(spec, str) and _is_set_name(text):
        if text in parameter_set_names():
            return load_parameter_set(text), text
        if not Path(text).exists():
            raise InvalidParameter(f"--params {text!r} is neither a parameter set ({', '.join(parameter_set_names())})"
                                   " nor a file")
    if not Path(text).exists():  # anything else there (a folder, /dev/zero): SystemParams.load says what it is
        raise InvalidParameter(f"parameter file not found: {text}")
    return SystemParams.load(text), text
