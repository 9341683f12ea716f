"""What the tuner may change: knobs over the parameters of ``SystemParams`` (docs/tuning.md).

A :class:`Knob` samples one number in [low, high] (log-uniform when ``log``) and writes it into
one or more parameters, named by their dotted path in the parameter file (``cost.collision.rho``,
``control.k_B2``). Tying several parameters to one knob is how the passivity relations of
section III stay true while the gains move: the matched gain writes k_A, k_A1, k_A2 and k_M
together (k_M = k_A in teleoperation, = k_A2 near the object, = k_A1 far from it).

Every knob is checked against the documented valid range of each parameter it writes
(docs/parameters.md, "Valid ranges"), so a search can only propose parameter sets the library
accepts. A space can be read from a TOML file (:func:`load_space`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hsc.errors import InvalidParameter
from hsc.params import SystemParams, parameter_range

MATCHED_GAINS = ("control.k_A", "control.k_A1", "control.k_A2", "control.k_M")


@dataclass(frozen=True)
class Knob:
    """One searched number: its name in the search, its bounds and the parameters it sets."""

    name: str
    low: float
    high: float
    log: bool = False
    targets: tuple[str, ...] = ()  # dotted parameter paths; () means (name,)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidParameter(f"a knob needs a name, got {self.name!r}")
        for bound in (self.low, self.high):
            if isinstance(bound, bool) or not isinstance(bound, int | float) or not math.isfinite(bound):
                raise InvalidParameter(f"knob {self.name}: bounds must be finite numbers, got {bound!r}")
        if not self.low < self.high:
            raise InvalidParameter(f"knob {self.name}: low must be below high, got [{self.low}, {self.high}]")
        if self.log and self.low <= 0.0:
            raise InvalidParameter(f"knob {self.name}: a log-uniform knob needs low > 0, got {self.low}")
        for target in self.parameters:
            try:
                valid = parameter_range(target)
            except InvalidParameter as exc:
                raise InvalidParameter(f"knob {self.name}: {target} is not a tunable parameter") from exc
            if self.low < valid.lo or self.high > valid.hi:
                raise InvalidParameter(f"knob {self.name}: [{self.low}, {self.high}] leaves the valid range of "
                                       f"{target}, [{valid.lo}, {valid.hi}]")

    @property
    def parameters(self) -> tuple[str, ...]:
        return self.targets or (self.name,)


@dataclass(frozen=True)
class SearchSpace:
    """The knobs of one search (names unique, no parameter written by two knobs)."""

    knobs: tuple[Knob, ...]

    def __post_init__(self) -> None:
        if not self.knobs:
            raise InvalidParameter("a search space needs at least one knob")
        names = [k.name for k in self.knobs]
        if len(set(names)) != len(names):
            raise InvalidParameter(f"knob names must be unique, got {names}")
        written = [p for k in self.knobs for p in k.parameters]
        twice = sorted({p for p in written if written.count(p) > 1})
        if twice:
            raise InvalidParameter(f"parameters set by more than one knob: {', '.join(twice)}")

    def overrides(self, values: Mapping[str, float]) -> dict[str, float]:
        """The parameter overrides {dotted path: value} of one point {knob name: value}."""
        missing = [k.name for k in self.knobs if k.name not in values]
        if missing:
            raise InvalidParameter(f"no value for the knobs {', '.join(missing)}")
        return {target: float(values[k.name]) for k in self.knobs for target in k.parameters}

    def point_of(self, params: SystemParams) -> dict[str, float]:
        """The knob values of ``params`` (each knob's first parameter), clipped into the knob's bounds."""
        flat = _flatten(params.to_dict())
        return {k.name: min(max(float(flat[k.parameters[0]]), k.low), k.high) for k in self.knobs}

    def apply(self, base: SystemParams, values: Mapping[str, float]) -> SystemParams:
        return base.with_overrides(self.overrides(values))


def _flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, path + "."))
        else:
            out[path] = value
    return out


def default_space(free_gains: bool = False) -> SearchSpace:
    """The cost's barrier shapes and weights, B's gains and the operator channel's gain.

    Bounds: about a decade around the study set's values (docs/parameters.md), inside the valid
    ranges. ``free_gains`` searches k_A, k_A1, k_A2 and k_M separately (the passivity relations
    of section III are then not kept).
    """
    knobs = [
        Knob("cost.joint_limits.rho", 0.01, 1.0, log=True),
        Knob("cost.joint_limits.alpha", 3.0, 100.0, log=True),
        Knob("cost.singularity.rho", 1e-4, 1e-2, log=True),
        Knob("cost.collision.rho", 2e-4, 2e-2, log=True),
        Knob("cost.collision.alpha", 20.0, 120.0),
        Knob("cost.collision.beta", 0.5, 2.0),
        Knob("cost.environment.rho", 2e-4, 2e-2, log=True),
        Knob("cost.environment.alpha", 20.0, 120.0),
        Knob("control.k_B1", 0.3, 3.0, log=True),
        Knob("control.k_B2", 0.05, 1.0, log=True),
    ]
    if free_gains:
        knobs += [Knob(name, 0.5, 2.0, log=True) for name in MATCHED_GAINS]
    else:
        knobs.append(Knob("matched_gain", 0.5, 2.0, log=True, targets=MATCHED_GAINS))
    return SearchSpace(tuple(knobs))


def load_space(path: str | Path) -> SearchSpace:
    """A space from TOML: one table per knob under ``[knobs]``, e.g.

        [knobs."cost.collision.rho"]
        low = 2e-4
        high = 2e-2
        log = true

        [knobs.matched_gain]
        low = 0.5
        high = 2.0
        targets = ["control.k_A", "control.k_A1", "control.k_A2", "control.k_M"]
    """
    from hsc.toml_io import read_toml

    data = read_toml(path, "search space", InvalidParameter)
    tables = data.get("knobs")
    if not isinstance(tables, Mapping) or not tables:
        raise InvalidParameter(f"{path}: a search space needs a [knobs] table with at least one knob")
    knobs = []
    for name, table in tables.items():
        if not isinstance(table, Mapping):
            raise InvalidParameter(f"{path}: knobs.{name} must be a table")
        unknown = set(table) - {"low", "high", "log", "targets"}
        if unknown:
            raise InvalidParameter(f"{path}: knobs.{name} has unknown keys {', '.join(sorted(unknown))}")
        targets = table.get("targets", ())
        if not isinstance(targets, Iterable) or isinstance(targets, str) or \
                not all(isinstance(t, str) for t in targets):
            raise InvalidParameter(f"{path}: knobs.{name}.targets must be a list of parameter names")
        log = table.get("log", False)
        if not isinstance(log, bool):
            raise InvalidParameter(f"{path}: knobs.{name}.log must be true or false")
        knobs.append(Knob(str(name), table.get("low"), table.get("high"), log, tuple(targets)))  # type: ignore[arg-type]
    return SearchSpace(tuple(knobs))
