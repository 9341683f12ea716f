"""Design of the virtual user study (paper sec. IV-A/IV-B): N subjects, each doing the eight
conditions once, in an order counterbalanced by a balanced Latin square.

Order: a Williams design for the eight conditions. Row ``r`` of the square is the first row
shifted by ``r`` (mod 8); the first row is 0, 1, 7, 2, 6, 3, 5, 4 (alternately one step up and
one step down from both ends). Across the eight rows each condition stands once in every
position, and every ordered pair of different conditions follows directly after each other
exactly once (first-order carry-over balance). Subject ``i`` uses row ``i mod 8``, so a study
of a multiple of eight subjects is fully balanced.

Seeds (``seed_scheme``): every trial is a pure function of (condition, subject, seed), so any
trial can be run alone, in any order and on any machine, with the same result.

* ``"population"`` (default): the seed passed to the trial function is the study seed. This is
  the contract of :func:`hsc.trial.run_trial`: ``seed`` selects the population, the participant
  is ``sample_subject(subject, seed)`` (the same person in all eight conditions, as a
  repeated-measures design needs) and the trial's own noise is seeded with (seed, subject,
  condition index) inside the trial. ``hsc trial --condition C --subject i --seed S`` repeats
  a trial of the study.
* ``"per_trial"``: the seed passed is a hash of (study seed, subject, condition) through
  ``numpy.random.SeedSequence(entropy=study_seed, spawn_key=(subject, condition_index))``, for
  trial functions whose seed is a per-trial noise seed only. With ``run_trial`` it would draw a
  different simulated person for every trial and destroy the within-subject structure.

The optional practice trial (the paper's "about ten minutes practicing", not analysed) uses
the subject's first condition; under ``"per_trial"`` it has its own key, under
``"population"`` it repeats the first condition's trial (an expert does not learn; a novice's
skill is that of its trial's place in the order, hsc.operator.population, and the practice trial uses the first's).

Autonomy levels (``autonomy_levels``, ``hsc study --autonomy``): with one level (the default, the
parameter set's) the design is the paper's. With several, every shared-control (S) condition is
run once per level and every teleoperation (T) condition once, since the controller never runs the
near-object law in T and its result does not depend on the level. A subject still does the eight
conditions in its Williams-square row; at an S condition it does that condition's trials one after
the other, the levels in the subject's own order: row ``subject mod L`` of a Williams square of the
L levels (even L), or of the 2L rows of a Williams square and its mirror image (odd L), so a multiple
of L (2L when odd) subjects balances the levels' positions and first-order carry-over within each S
condition (the same level order at every S condition of a subject). Positions count the subject's
trials 1..4 L + 4. A level does not change a trial's seed: under both seed schemes the levels of an
S condition see the same participant and the same noise, so their differences are paired (common
random numbers). Novices learn by the condition's place in the eight (``hsc.trial.study_position``),
not by the longer design's trial count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.conditions import ALL_CONDITIONS, Condition
from hsc.errors import InvalidParameter
from hsc.params import AUTONOMY_LEVEL_NAMES

CONDITION_NAMES: tuple[str, ...] = tuple(c.name for c in ALL_CONDITIONS)
"""The eight condition names in the order of :data:`hsc.conditions.ALL_CONDITIONS`."""

_SEED_MASK = (1 << 63) - 1  # seeds fit a signed 64-bit SQLite INTEGER
SEED_SCHEMES: tuple[str, ...] = ("population", "per_trial")


def williams_square(n: int) -> list[list[int]]:
    """Balanced Latin square of order ``n`` (even): ``n`` rows, each a permutation of 0..n-1.

    Every symbol is in every column once; every ordered pair (a, b), a != b, appears as
    neighbours (a directly before b) in exactly one row.
    """
    if n < 2 or n % 2:
        raise InvalidParameter(f"a single Williams square needs an even order >= 2, got {n}")
    return _cyclic_rows(n)


def _cyclic_rows(n: int) -> list[list[int]]:
    """The first row 0, 1, n-1, 2, n-2, ... (alternately one step up and one down from both ends)
    and its ``n`` cyclic shifts."""
    first = [0]
    low, high = 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    return [[(symbol + shift) % n for symbol in first] for shift in range(n)]


LATIN_SQUARE: tuple[tuple[int, ...], ...] = tuple(tuple(row) for row in williams_square(len(ALL_CONDITIONS)))
"""Williams square of the eight conditions (entries are indices into ALL_CONDITIONS)."""


def level_order(subject: int, levels: tuple[str, ...]) -> tuple[str, ...]:
    """The autonomy levels in the order subject ``subject`` does them at every S condition: row
    ``subject mod L`` of a Williams square of the L levels, for odd L of the square and its mirror
    (2L rows; module docstring)."""
    if subject < 0:
        raise InvalidParameter(f"subject numbers start at 0, got {subject}")
    n = len(levels)
    if n < 2:
        return tuple(levels)
    rows = williams_square(n) if n % 2 == 0 else _odd_williams_rows(n)
    return tuple(levels[i] for i in rows[subject % len(rows)])


def _odd_williams_rows(n: int) -> list[list[int]]:
    """2n rows for odd ``n``: the cyclic rows of the zig-zag first row and their reverses; every
    ordered pair of different symbols follows directly after each other exactly twice."""
    rows = _cyclic_rows(n)
    return rows + [list(reversed(row)) for row in rows]


def condition_order(subject: int) -> tuple[str, ...]:
    """Names of the eight conditions in the order subject ``subject`` does them (row subject mod 8)."""
    if subject < 0:
        raise InvalidParameter(f"subject numbers start at 0, got {subject}")
    return tuple(CONDITION_NAMES[i] for i in LATIN_SQUARE[subject % len(LATIN_SQUARE)])


def trial_seed(study_seed: int, subject: int, condition: str | int, practice: bool = False) -> int:
    """Seed of one trial: a hash of (study seed, subject, condition index[, practice]) through
    ``numpy.random.SeedSequence(entropy=study_seed, spawn_key=...)``; 0 <= seed < 2**63."""
    if study_seed < 0 or subject < 0:
        raise InvalidParameter(f"study seed and subject must be >= 0, got {study_seed}, {subject}")
    index = CONDITION_NAMES.index(condition) if isinstance(condition, str) else int(condition)
    if not 0 <= index < len(CONDITION_NAMES):
        raise InvalidParameter(f"condition index out of range: {condition!r}")
    key = (subject, index, 1) if practice else (subject, index)
    state = np.random.SeedSequence(entropy=study_seed, spawn_key=key).generate_state(1, np.uint64)
    return int(state[0]) & _SEED_MASK


def check_autonomy_levels(levels: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """``levels`` as a tuple, refused (InvalidParameter, one line) when empty, unknown or repeated."""
    levels = tuple(levels)
    unknown = [level for level in levels if level not in AUTONOMY_LEVEL_NAMES]
    if unknown or not levels:
        raise InvalidParameter(f"unknown autonomy level {unknown[0] if unknown else ''!r}; valid: "
                               f"{', '.join(AUTONOMY_LEVEL_NAMES)}")
    if len(set(levels)) != len(levels):
        raise InvalidParameter(f"autonomy levels listed twice: {', '.join(levels)}")
    return levels


@dataclass(frozen=True)
class TrialSpec:
    """One planned trial. ``position`` is 1.. in the subject's order, 0 for the practice trial.
    ``autonomy``: the autonomy level the trial runs with, "" when the study has one level (the
    parameter set's) or for a T condition of a study of several (module docstring)."""

    subject: int
    condition: str
    position: int
    practice: bool
    seed: int
    autonomy: str = ""

    @property
    def condition_index(self) -> int:
        return CONDITION_NAMES.index(self.condition)

    @property
    def series_name(self) -> str:
        """File name of the trial's time series inside ``trials/``."""
        middle = "_practice_" if self.practice else "_"
        level = f"_{self.autonomy}" if self.autonomy else ""
        return f"{self.subject:03d}{middle}{self.condition}{level}.parquet"

    @property
    def label(self) -> str:
        level = f" {self.autonomy}" if self.autonomy else ""
        return f"subject {self.subject} {self.condition}{level}{' (practice)' if self.practice else ''}"


@dataclass(frozen=True)
class StudyDesign:
    """``subjects`` virtual participants x the eight conditions (+ one practice trial each), the S
    conditions once per autonomy level when ``autonomy_levels`` has several (module docstring;
    empty or one level: the paper's design)."""

    subjects: int
    seed: int = 0
    practice: bool = False
    seed_scheme: str = "population"
    autonomy_levels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.subjects, bool) or not isinstance(self.subjects, int) or self.subjects < 1:
            raise InvalidParameter(f"the number of subjects must be an integer >= 1, got {self.subjects!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameter(f"the study seed must be an integer >= 0, got {self.seed!r}")
        if self.seed_scheme not in SEED_SCHEMES:
            raise InvalidParameter(f"unknown seed scheme {self.seed_scheme!r}; valid: {', '.join(SEED_SCHEMES)}")
        if self.autonomy_levels:
            object.__setattr__(self, "autonomy_levels", check_autonomy_levels(self.autonomy_levels))

    @property
    def levels_vary(self) -> bool:
        """Whether the S conditions run at several autonomy levels (the trials then name their level)."""
        return len(self.autonomy_levels) > 1

    def seed_of(self, subject: int, condition: str, practice: bool = False) -> int:
        """The seed passed to the trial function for one trial (see the module docstring)."""
        if self.seed_scheme == "population":
            return self.seed
        return trial_seed(self.seed, subject, condition, practice)

    def order(self, subject: int) -> tuple[str, ...]:
        return condition_order(subject)

    def subject_cells(self, subject: int) -> list[tuple[str, str]]:
        """(condition, level) of the subject's trials in order; level "" where it does not vary."""
        levels = level_order(subject, self.autonomy_levels) if self.levels_vary else ("",)
        return [(name, level) for name in self.order(subject)
                for level in (levels if Condition.parse(name).shared_control else ("",))]

    def subject_trials(self, subject: int) -> list[TrialSpec]:
        cells = self.subject_cells(subject)
        trials = []
        if self.practice:
            name, level = cells[0]
            trials.append(TrialSpec(subject, name, 0, True, self.seed_of(subject, name, True), level))
        for position, (name, level) in enumerate(cells, start=1):
            trials.append(TrialSpec(subject, name, position, False, self.seed_of(subject, name), level))
        return trials

    def trials(self) -> list[TrialSpec]:
        """All trials, subject by subject, each subject's in its order (practice first)."""
        return [spec for subject in range(self.subjects) for spec in self.subject_trials(subject)]

    @property
    def balanced(self) -> bool:
        """True when every row of the squares is used equally often (subjects a multiple of 8, and of
        the level square's rows when the levels vary)."""
        n = len(self.autonomy_levels)
        level_rows = 1 if not self.levels_vary else n if n % 2 == 0 else 2 * n
        return self.subjects % len(LATIN_SQUARE) == 0 and self.subjects % level_rows == 0

    @property
    def trials_per_subject(self) -> int:
        """Analysed trials of one subject (the practice trial not counted)."""
        return len(self.subject_cells(0))
