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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsc.conditions import ALL_CONDITIONS
from hsc.errors import InvalidParameter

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


@dataclass(frozen=True)
class TrialSpec:
    """One planned trial. ``position`` is 1..8 in the subject's order, 0 for the practice trial."""

    subject: int
    condition: str
    position: int
    practice: bool
    seed: int

    @property
    def condition_index(self) -> int:
        return CONDITION_NAMES.index(self.condition)

    @property
    def series_name(self) -> str:
        """File name of the trial's time series inside ``trials/``."""
        middle = "_practice_" if self.practice else "_"
        return f"{self.subject:03d}{middle}{self.condition}.parquet"

    @property
    def label(self) -> str:
        return f"subject {self.subject} {self.condition}{' (practice)' if self.practice else ''}"


@dataclass(frozen=True)
class StudyDesign:
    """``subjects`` virtual participants x the eight conditions (+ one practice trial each)."""

    subjects: int
    seed: int = 0
    practice: bool = False
    seed_scheme: str = "population"

    def __post_init__(self) -> None:
        if isinstance(self.subjects, bool) or not isinstance(self.subjects, int) or self.subjects < 1:
            raise InvalidParameter(f"the number of subjects must be an integer >= 1, got {self.subjects!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameter(f"the study seed must be an integer >= 0, got {self.seed!r}")
        if self.seed_scheme not in SEED_SCHEMES:
            raise InvalidParameter(f"unknown seed scheme {self.seed_scheme!r}; valid: {', '.join(SEED_SCHEMES)}")

    def seed_of(self, subject: int, condition: str, practice: bool = False) -> int:
        """The seed passed to the trial function for one trial (see the module docstring)."""
        if self.seed_scheme == "population":
            return self.seed
        return trial_seed(self.seed, subject, condition, practice)

    def order(self, subject: int) -> tuple[str, ...]:
        return condition_order(subject)

    def subject_trials(self, subject: int) -> list[TrialSpec]:
        order = self.order(subject)
        trials = []
        if self.practice:
            trials.append(TrialSpec(subject, order[0], 0, True, self.seed_of(subject, order[0], True)))
        for position, name in enumerate(order, start=1):
            trials.append(TrialSpec(subject, name, position, False, self.seed_of(subject, name)))
        return trials

    def trials(self) -> list[TrialSpec]:
        """All trials, subject by subject, each subject's in its order (practice first)."""
        return [spec for subject in range(self.subjects) for spec in self.subject_trials(subject)]

    @property
    def balanced(self) -> bool:
        """True when every row of the square is used equally often (subjects a multiple of 8)."""
        return self.subjects % len(LATIN_SQUARE) == 0
