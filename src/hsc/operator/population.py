"""Populations of virtual participants: how skilled a simulated operator is with the 6-DoF handle.

A participant is a :class:`~hsc.operator.subject.SubjectProfile` (the person: delays, impedance,
tremor, ..., drawn by :func:`hsc.operator.subject.sample_subject`) plus a :class:`Skill` (how well the person commands a
full 6-DoF handle). The ``expert`` skill is the original model of docs/human-model.md, unchanged:
exact knowledge of the interface map, 20 % translation kept while rotating. A ``novice`` adds what
makes 6-DoF teleoperation hard for a newcomer, each value with its source or its status in
docs/human-model.md ("Populations"):

- serial allocation of translation and rotation (``serial_share``, Masliah & Milgram 2000);
- the view/master-frame misalignment: the newcomer compensates only part of it
  (``view_compensation``), so its strokes go off in a rotated direction, and it pauses to rotate
  the map mentally before each new movement (``mental_rotation_rate``, Shepard & Metzler 1971);
- unintended handle rotation while translating (``crosstalk``; coordination of 6-DoF movement,
  Zhai & Milgram 1998);
- slower and noisier orientation control (``angular_speed_factor``, ``rotation_noise_factor``);
- larger depth misjudgement through the monitor (``depth_bias_gain``, Renner et al. 2013);
- learning over the study's trials: every deficit shrinks with a power law of practice
  (:func:`learning_factor`, Newell & Rosenbloom 1981) from its value after the paper's ten minutes
  of practice.

The ``paper`` population mixes them as the paper's did: of every 15 subjects, 4 (``subject % 15 <
4``) had used haptic interfaces before (experts), the others are novices.

Units: rad, m, s; ``crosstalk`` in rad of handle rotation per m of handle translation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from hsc.errors import InvalidParameter

__all__ = ["EXPERT", "LEARNING_EXPONENT", "NOVICE", "POPULATIONS", "POPULATION_TRIAL_FN", "PRACTICE_TRIALS",
           "SERIAL_TRANSLATION_SHARE", "Skill", "crosstalk_axes", "is_expert", "learning_factor", "population_skill",
           "skill_at", "view_angle"]

# The paper's participants practised "about ten minutes" before the study (sec. IV-A). A novice's
# trial lasts about a minute with its resets, so ten minutes are taken as PRACTICE_TRIALS trials.
PRACTICE_TRIALS = 10
# Exponent of the power law of practice (deficit ~ trials^-alpha). Assumed round value: no exponent for
# 6-DoF teleoperation was found; practice curves of motor skills have exponents of a few tenths.
LEARNING_EXPONENT = 0.4
EXPERTS_PER_15 = 4  # the paper: 4 of its 15 subjects had used haptic interfaces before
SERIAL_TRANSLATION_SHARE = 0.2  # [-] the expert's translation speed kept while the orientation error is over
#                                  twice its tolerance (teleoperation only: in shared control the autonomy
#                                  points); 6-DoF control allocated serially (Masliah & Milgram 2000)


@dataclass(frozen=True)
class Skill:
    """How a participant commands the 6-DoF handle (docs/human-model.md, "Populations").

    Attributes:
        name: population label ("expert" or "novice").
        serial_share: [-] share of the translation speed kept in teleoperation while the orientation
            error is more than twice its tolerance (ramp from one tolerance); 0 = strictly serial.
        view_compensation: [-] share of the angle between the operator's line of sight and the
            master frame that the operator's map of the handle takes into account (1 = exact).
        mental_rotation_rate: [rad/s] speed of the mental rotation of the map before each new
            movement; the pause is (1 - view_compensation) x view angle / rate (inf: no pause).
        crosstalk: [rad/m] unintended handle rotation per metre of handle translation (direction a
            fixed random unit axis per subject, perpendicular to the stroke).
        angular_speed_factor: [-] factor on the subject's peak angular speed.
        rotation_noise_factor: [-] factor on the motor noise of the rotational components.
        depth_bias_gain: [-] factor on the subject's depth misjudgement (``depth_bias``).
    """

    name: str = "expert"
    serial_share: float = SERIAL_TRANSLATION_SHARE
    view_compensation: float = 1.0
    mental_rotation_rate: float = math.inf
    crosstalk: float = 0.0
    angular_speed_factor: float = 1.0
    rotation_noise_factor: float = 1.0
    depth_bias_gain: float = 1.0

    def __post_init__(self) -> None:
        checks = {"serial_share": (0.0, 1.0), "view_compensation": (0.0, 1.0), "crosstalk": (0.0, 10.0),
                  "angular_speed_factor": (0.05, 1.0), "rotation_noise_factor": (1.0, 10.0),
                  "depth_bias_gain": (0.0, 5.0)}
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise InvalidParameter(f"Skill.{name} must be in [{lo:g}, {hi:g}], got {value!r}")
        rate = self.mental_rotation_rate
        if not (isinstance(rate, int | float) and rate > 0 and not math.isnan(rate)):
            raise InvalidParameter(f"Skill.mental_rotation_rate must be > 0 [rad/s] (inf: no pause), got {rate!r}")

    @property
    def is_expert(self) -> bool:
        """True for the original, exact model (no added difficulty)."""
        return self == replace(EXPERT, name=self.name)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


EXPERT = Skill()
"""The original participant of docs/human-model.md (exact interface map)."""

NOVICE = Skill(
    name="novice",
    serial_share=0.0,  # strictly serial: translation or rotation, not both (Masliah & Milgram 2000)
    view_compensation=0.5,  # assumed round value after ten minutes of practice
    mental_rotation_rate=math.radians(60.0),  # Shepard & Metzler 1971: ~60 deg/s
    crosstalk=0.5,  # assumed round value (no published figure for a Virtuose-like handle)
    angular_speed_factor=0.5,  # assumed round value
    rotation_noise_factor=2.0,  # assumed round value
    depth_bias_gain=2.0,  # 10 % of the viewing distance instead of the expert's 5 % (Renner et al. 2013: 10-30 %)
)
"""A newcomer after the paper's ten minutes of practice (study position 1); values and sources in
docs/human-model.md, "Populations"."""

POPULATIONS = ("expert", "novice", "paper")
# the study's trial function per population, by name (the study folder records it, so a folder cannot be
# resumed with another population); None: the default, hsc.trial.run_trial (the expert)
POPULATION_TRIAL_FN: dict[str, str | None] = {"expert": None, "novice": "hsc.trial:novice_trial",
                                              "paper": "hsc.trial:paper_trial"}


def learning_factor(position: int, practice_trials: int = PRACTICE_TRIALS,
                    exponent: float = LEARNING_EXPONENT) -> float:
    """Share [-] of the novice deficit left at study trial ``position`` (1..8; 0 = a practice trial
    at the end of the practice): power law of practice, ((P + 1) / (P + position))^alpha, so 1 at
    the first study trial and (11/18)^0.4 = 0.82 at the eighth."""
    if isinstance(position, bool) or not isinstance(position, int | np.integer) or position < 0:
        raise InvalidParameter(f"position must be an integer >= 0, got {position!r}")
    return float(((practice_trials + 1) / (practice_trials + max(int(position), 1))) ** exponent)


def _blend(novice: float, expert: float, share: float) -> float:
    return expert + (novice - expert) * share


def skill_at(base: Skill, position: int) -> Skill:
    """``base`` after ``position`` study trials of learning: every deficit relative to the expert
    (for the mental rotation: its time per radian) scaled by :func:`learning_factor`."""
    if base.is_expert:
        return base
    share = learning_factor(position)
    e = EXPERT
    inv_rate = _blend(1.0 / base.mental_rotation_rate, 0.0, share)
    return Skill(
        name=base.name,
        serial_share=_blend(base.serial_share, e.serial_share, share),
        view_compensation=_blend(base.view_compensation, e.view_compensation, share),
        mental_rotation_rate=math.inf if inv_rate == 0.0 else 1.0 / inv_rate,
        crosstalk=_blend(base.crosstalk, e.crosstalk, share),
        angular_speed_factor=_blend(base.angular_speed_factor, e.angular_speed_factor, share),
        rotation_noise_factor=_blend(base.rotation_noise_factor, e.rotation_noise_factor, share),
        depth_bias_gain=_blend(base.depth_bias_gain, e.depth_bias_gain, share),
    )


def is_expert(population: str, subject: int) -> bool:
    """Whether subject ``subject`` of ``population`` is an expert (``paper``: subject % 15 < 4)."""
    if population not in POPULATIONS:
        raise InvalidParameter(f"unknown population {population!r}; valid: {', '.join(POPULATIONS)}")
    if population == "paper":
        return subject % 15 < EXPERTS_PER_15
    return population == "expert"


def population_skill(population: str, subject: int, position: int) -> Skill:
    """The skill of subject ``subject`` of ``population`` at study position ``position``."""
    if is_expert(population, subject):
        return EXPERT
    return skill_at(NOVICE, position)


def view_angle(line_of_sight: np.ndarray, R_world_master: np.ndarray | None = None) -> float:
    """Signed angle [rad] about world z from the master frame's x axis (in world) to the operator's
    horizontal line of sight (3,), in (-pi, pi]."""
    x = np.eye(3)[:, 0] if R_world_master is None else np.asarray(R_world_master, dtype=float)[:, 0]
    los = np.asarray(line_of_sight, dtype=float)
    return float(math.atan2(x[0] * los[1] - x[1] * los[0], x[0] * los[0] + x[1] * los[1]))


def crosstalk_axes(skill: Skill, seed: int, subject: int) -> np.ndarray:
    """Crosstalk matrix C (3, 3) [rad/m]: unintended handle angular velocity C v per handle velocity v
    (W). C = crosstalk x [a]_x with a fixed random unit axis a per subject (its own stream, so the
    subject's profile and noise are unchanged): the handle turns about a x v, perpendicular to the
    stroke, at ``crosstalk`` rad per metre."""
    if skill.crosstalk == 0.0:
        return np.zeros((3, 3))
    rng = np.random.default_rng([int(seed), int(subject), 7919])
    a = rng.standard_normal(3)
    a /= np.linalg.norm(a)
    skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return skill.crosstalk * skew
