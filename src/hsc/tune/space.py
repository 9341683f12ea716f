"""What the tuner may change: knobs over the parameters of ``SystemParams`` (docs/tuning.md).

A :class:`Knob` samples one number in [low, high] (log-uniform when ``log``) and writes it into
one or more parameters, named by their dotted path in the parameter file (``cost.collision.rho``,
``control.k_B2``). Tying several parameters to one knob is how the passivity relations of
section III stay true while the gains move: the matched gain writes k_A, k_A1, k_A2 and k_M
together (k_M = k_A in teleoperation, = k_A2 near the object, = k_A1 far from it).

Every knob is checked against the documented valid range of each parameter it writes
(docs/parameters.md, "Valid ranges"), so a search can only propose parameter sets the library
accepts. A :class:`ChoiceKnob` picks one of a list of words for a word-valued parameter, such as
the autonomy level ``control.autonomy`` (hsc.control.autonomy; Optuna's categorical distribution).
A space can be read from a TOML file (:func:`load_space`).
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
AUTONOMY_PARAMETER = "control.autonomy"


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
class ChoiceKnob:
    """One searched category: its name in the search, the words it may take and the parameters it
    sets (each a word-valued parameter that accepts every choice)."""

    name: str
    choices: tuple[str, ...]
    targets: tuple[str, ...] = ()  # dotted parameter paths; () means (name,)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidParameter(f"a knob needs a name, got {self.name!r}")
        object.__setattr__(self, "choices", tuple(self.choices))
        if not self.choices or not all(isinstance(c, str) and c for c in self.choices):
            raise InvalidParameter(f"knob {self.name}: choices must be a non-empty list of words, got "
                                   f"{list(self.choices)!r}")
        if len(set(self.choices)) != len(self.choices):
            raise InvalidParameter(f"knob {self.name}: a choice is listed twice in {list(self.choices)}")
        defaults = _flatten(SystemParams().to_dict())
        for target in self.parameters:
            if not isinstance(defaults.get(target), str):
                raise InvalidParameter(f"knob {self.name}: {target} is not a word-valued parameter")
            for choice in self.choices:
                try:
                    SystemParams().with_overrides({target: choice})
                except InvalidParameter as exc:  # the parameter's own refusal, naming the knob
                    raise InvalidParameter(f"knob {self.name}: {exc}") from None

    @property
    def parameters(self) -> tuple[str, ...]:
        return self.targets or (self.name,)


AnyKnob = Knob | ChoiceKnob


def autonomy_knob(levels: Iterable[str]) -> ChoiceKnob:
    """The knob over the autonomy level ``control.autonomy`` (``hsc tune --autonomy-levels``)."""
    return ChoiceKnob(AUTONOMY_PARAMETER, tuple(levels))


@dataclass(frozen=True)
class SearchSpace:
    """The knobs of one search (names unique, no parameter written by two knobs)."""

    knobs: tuple[AnyKnob, ...]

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

    def with_knob(self, knob: AnyKnob) -> SearchSpace:
        """This space and one knob more (checked like any space)."""
        return SearchSpace((*self.knobs, knob))

    def overrides(self, values: Mapping[str, float | str]) -> dict[str, float | str]:
        """The parameter overrides {dotted path: value} of one point {knob name: value}."""
        missing = [k.name for k in self.knobs if k.name not in values]
        if missing:
            raise InvalidParameter(f"no value for the knobs {', '.join(missing)}")
        out: dict[str, float | str] = {}
        for k in self.knobs:
            value = values[k.name]
            if isinstance(k, ChoiceKnob):
                if value not in k.choices:
                    raise InvalidParameter(f"knob {k.name}: {value!r} is not one of {', '.join(k.choices)}")
                out.update({target: str(value) for target in k.parameters})
            else:
                out.update({target: float(value) for target in k.parameters})
        return out

    def point_of(self, params: SystemParams) -> dict[str, float | str]:
        """The knob values of ``params`` (each knob's first parameter), clipped into the knob's bounds;
        a choice knob takes the parameter's word, or its first choice when the word is not among them."""
        flat = _flatten(params.to_dict())
        point: dict[str, float | str] = {}
        for k in self.knobs:
            value = flat[k.parameters[0]]
            if isinstance(k, ChoiceKnob):
                point[k.name] = value if value in k.choices else k.choices[0]
            else:
                point[k.name] = min(max(float(value), k.low), k.high)
        return point

    def apply(self, base: SystemParams, values: Mapping[str, float | str]) -> SystemParams:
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


def default_space(free_gains: bool = False, autonomy_levels: Iterable[str] | None = None) -> SearchSpace:
    """The cost's barrier shapes and weights, B's gains and the operator channel's gain.

    Bounds: about a decade around the study set's values (docs/parameters.md), inside the valid
    ranges. ``free_gains`` searches k_A, k_A1, k_A2 and k_M separately (the passivity relations
    of section III are then not kept). ``autonomy_levels`` adds the autonomy level as a choice
    among them (:func:`autonomy_knob`).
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
    space = SearchSpace(tuple(knobs))
    return space if autonomy_levels is None else space.with_knob(autonomy_knob(autonomy_levels))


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

        [knobs.autonomy]
        choices = ["pointing", "pointing+roll"]
        targets = ["control.autonomy"]

    A table with ``choices`` is a :class:`ChoiceKnob` (no ``low``, ``high`` or ``log``).
    """
    from hsc.toml_io import read_toml

    data = read_toml(path, "search space", InvalidParameter)
    tables = data.get("knobs")
    if not isinstance(tables, Mapping) or not tables:
        raise InvalidParameter(f"{path}: a search space needs a [knobs] table with at least one knob")
    knobs: list[AnyKnob] = []
    for name, table in tables.items():
        if not isinstance(table, Mapping):
            raise InvalidParameter(f"{path}: knobs.{name} must be a table")
        allowed = {"choices", "targets"} if "choices" in table else {"low", "high", "log", "targets"}
        unknown = set(table) - allowed
        if unknown:
            raise InvalidParameter(f"{path}: knobs.{name} has unknown keys {', '.join(sorted(unknown))}"
                                   + (" (a knob with choices takes only choices and targets)" if "choices" in table
                                      else ""))
        targets = table.get("targets", ())
        if not isinstance(targets, Iterable) or isinstance(targets, str) or \
                not all(isinstance(t, str) for t in targets):
            raise InvalidParameter(f"{path}: knobs.{name}.targets must be a list of parameter names")
        if "choices" in table:
            choices = table["choices"]
            if not isinstance(choices, list):
                raise InvalidParameter(f"{path}: knobs.{name}.choices must be a list of words")
            knobs.append(ChoiceKnob(str(name), tuple(choices), tuple(targets)))
            continue
        log = table.get("log", False)
        if not isinstance(log, bool):
            raise InvalidParameter(f"{path}: knobs.{name}.log must be true or false")
        knobs.append(Knob(str(name), table.get("low"), table.get("high"), log, tuple(targets)))  # type: ignore[arg-type]
    return SearchSpace(tuple(knobs))
