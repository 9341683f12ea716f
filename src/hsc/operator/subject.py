"""The person behind a virtual participant (paper sec. IV-A): a :class:`SubjectProfile` drawn from
the documented ranges :data:`RANGES` (docs/human-model.md, "The participant").

:func:`sample_subject` draws subject ``subject`` of the population ``seed`` reproducibly: the same
``(seed, subject)`` always gives the same profile. How the person commands a 6-DoF handle (expert
or novice) is the separate :class:`hsc.operator.population.Skill`.

Units: SI (m, rad, s, N, N m); each range names its unit and its source.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from hsc.errors import InvalidParameter

__all__ = ["APPROACH_HEIGHT", "LOOP_GAIN_DELAY", "RANGES", "ROTATION_LENGTH", "ROTATIONAL_DAMPING_RATIO",
           "ParameterRange", "SubjectProfile", "sample_subject"]


class ParameterRange(NamedTuple):
    """Documented range of one subject parameter (docs/human-model.md)."""

    low: float
    high: float
    unit: str
    source: str


# Rotational damping is proportional to the rotational stiffness (damping ~ 0.05 K, Selen et al. 2009).
ROTATIONAL_DAMPING_RATIO = 0.05  # [s]

RANGES: Mapping[str, ParameterRange] = MappingProxyType({
    "visual_delay": ParameterRange(0.15, 0.30, "s", "simple RT ~190 ms; visual feedback delay ~200 ms; McRuer "
                                   "effective delay 0.2-0.35 s"),
    "peak_speed": ParameterRange(0.08, 0.20, "m/s", "assumed: aimed peak gripper speed of a careful teleoperator"),
    "stiffness": ParameterRange(100.0, 550.0, "N/m", "van Beek et al. 2015 (135 N/m); simulation values up to "
                                "550 N/m"),
    "damping": ParameterRange(5.0, 25.0, "N s/m", "van Beek et al. 2015 (6.45 N s/m); 5.5-23.45 N s/m in "
                              "simulations"),
    "rotational_stiffness": ParameterRange(8.0, 23.0, "N m/rad", "Crisco et al. 2011, passive wrist"),
    "rotational_damping": ParameterRange(ROTATIONAL_DAMPING_RATIO * 8.0, ROTATIONAL_DAMPING_RATIO * 23.0,
                                         "N m s/rad", "0.05 s x rotational stiffness (Selen et al. 2009)"),
    "tremor_rms": ParameterRange(50e-6, 200e-6, "m", "Riviere et al. 1997; 50-200 um RMS in microsurgery"),
    "tremor_frequency": ParameterRange(8.0, 12.0, "Hz", "physiological tremor 6-12 Hz (Lakie et al. 2015)"),
    "motor_noise": ParameterRange(0.05, 0.15, "-", "assumed coefficient of variation of the velocity command, "
                                  "signal-dependent (Harris & Wolpert 1998)"),
    "position_tolerance": ParameterRange(0.005, 0.015, "m", "assumed (task spec of the issue)"),
    "orientation_tolerance": ParameterRange(math.radians(3.0), math.radians(8.0), "rad",
                                            "assumed (task spec of the issue)"),
    "comfort_fraction": ParameterRange(0.6, 0.8, "-", "assumed: share of the handle workspace used before "
                                       "clutching"),
    "depth_bias": ParameterRange(-0.06, 0.06, "m", "assumed: misjudged depth of the cube along the line of "
                                 "sight (screen view, no stereo); egocentric distances in mediated views are "
                                 "misjudged by 10-30 % (Renner et al. 2013 review)"),
    "approach_height": ParameterRange(0.08, 0.16, "m", "assumed: personal pre-grasp height above the cube centre"),
    "loop_gain_delay": ParameterRange(0.4, 0.8, "rad", "crossover frequency x effective delay of the visual "
                                      "loop: McRuer crossover model, crossover ~2-4 rad/s with 0.2-0.35 s delay "
                                      "(phase margin 67 deg down to 44 deg)"),
    "cue_compliance": ParameterRange(0.004, 0.012, "m/(s N)", "assumed: voluntary yielding to the guidance "
                                     "force, added to the wanted handle speed (operators who relax and let the "
                                     "cue guide them, Abbink et al. 2012)"),
})

# Defaults of a profile built by hand (docs/human-model.md, "assumptions").
LOOP_GAIN_DELAY = 0.4  # [-] visual feedback gain x delay: 0.4 rad of phase lost at crossover (margin ~65 deg)
APPROACH_HEIGHT = 0.12  # [m] pre-grasp point above the cube centre (the default subject's)
ROTATION_LENGTH = 0.3  # [m] peak angular speed = peak_speed / ROTATION_LENGTH [rad/s]


def _range_check(name: str, value: float) -> None:
    r = RANGES[name]
    if not (math.isfinite(value) and r.low - 1e-12 <= value <= r.high + 1e-12):
        raise InvalidParameter(f"SubjectProfile.{name} must be in [{r.low:g}, {r.high:g}] {r.unit}, got {value!r}")


@dataclass(frozen=True)
class SubjectProfile:
    """One virtual participant (units in :data:`RANGES`). ``tremor_rms`` is the RMS of the 3-D tremor
    displacement of the hand's equilibrium point; a profile with ``tremor_rms = 0`` or
    ``motor_noise = 0`` is allowed (noise-free tests)."""

    subject: int
    seed: int
    visual_delay: float  # [s]
    peak_speed: float  # [m/s] gripper speed aimed for
    stiffness: float  # [N/m] hand/arm endpoint, translational
    damping: float  # [N s/m]
    rotational_stiffness: float  # [N m/rad]
    rotational_damping: float  # [N m s/rad]
    tremor_rms: float  # [m]
    tremor_frequency: float  # [Hz]
    motor_noise: float  # [-]
    position_tolerance: float  # [m]
    orientation_tolerance: float  # [rad]
    comfort_fraction: float  # [-]
    depth_bias: float = 0.0  # [m] cube seen this much farther (+) or nearer (-) along the line of sight
    approach_height: float = APPROACH_HEIGHT  # [m] pre-grasp point above the cube centre
    cue_compliance: float = 0.0  # [m/(s N)] wanted handle speed added per newton of felt cue (0: ignore cues)
    loop_gain_delay: float = LOOP_GAIN_DELAY  # [rad] visual loop gain x delay (higher: faster, overshoots)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name in ("subject", "seed"):
                continue
            value = float(getattr(self, f.name))
            if f.name in ("tremor_rms", "motor_noise", "cue_compliance") and value == 0.0:
                continue
            _range_check(f.name, value)

    @property
    def feedback_gain(self) -> float:
        """Gain of the visual position/orientation loop [1/s], loop_gain_delay / visual_delay."""
        return self.loop_gain_delay / self.visual_delay

    @property
    def peak_angular_speed(self) -> float:
        """Fastest gripper rotation aimed for [rad/s]."""
        return self.peak_speed / ROTATION_LENGTH


def sample_subject(subject: int, seed: int = 0) -> SubjectProfile:
    """Subject ``subject`` of the population ``seed``: uniform draws within :data:`RANGES` from a
    NumPy Generator seeded with ``(seed, subject)`` (same arguments, same profile).

    A single "grip" level in [0, 1] sets translational stiffness and damping and the wrist stiffness
    together (stiffness and damping grow together with grip force, Van Doren 1998), each with a
    +-0.15 independent jitter, so a tense subject is stiff and well damped on every axis.
    """
    for name, value in (("subject", subject), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise InvalidParameter(f"{name} must be an integer >= 0, got {value!r}")
    rng = np.random.default_rng([int(seed), int(subject)])

    def lerp(name: str, u: float) -> float:
        r = RANGES[name]
        return float(r.low + min(1.0, max(0.0, u)) * (r.high - r.low))

    grip = float(rng.uniform())
    jitter = rng.uniform(-0.15, 0.15, 3)
    k_rot = lerp("rotational_stiffness", grip + jitter[2])
    return SubjectProfile(
        subject=int(subject), seed=int(seed),
        visual_delay=lerp("visual_delay", rng.uniform()),
        peak_speed=lerp("peak_speed", rng.uniform()),
        stiffness=lerp("stiffness", grip + jitter[0]),
        damping=lerp("damping", grip + jitter[1]),
        rotational_stiffness=k_rot,
        rotational_damping=ROTATIONAL_DAMPING_RATIO * k_rot,
        tremor_rms=lerp("tremor_rms", rng.uniform()),
        tremor_frequency=lerp("tremor_frequency", rng.uniform()),
        motor_noise=lerp("motor_noise", rng.uniform()),
        position_tolerance=lerp("position_tolerance", rng.uniform()),
        orientation_tolerance=lerp("orientation_tolerance", rng.uniform()),
        comfort_fraction=lerp("comfort_fraction", rng.uniform()),
        depth_bias=lerp("depth_bias", rng.uniform()),
        approach_height=lerp("approach_height", rng.uniform()),
        cue_compliance=lerp("cue_compliance", rng.uniform()),
        loop_gain_delay=lerp("loop_gain_delay", rng.uniform()),
    )
