"""The person behind a virtual participant (hsc.operator.subject): draws reproducible from
(seed, subject), inside the documented ranges, the grip coupling of the impedances, clear errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hsc
from hsc.operator.subject import RANGES, ROTATIONAL_DAMPING_RATIO, SubjectProfile, sample_subject


def test_subjects_stay_in_their_ranges() -> None:
    profiles = [sample_subject(s, seed) for seed in (0, 7) for s in range(100)]
    for p in profiles:
        for name, r in RANGES.items():
            value = getattr(p, name)
            assert r.low <= value <= r.high, (name, value)
        assert p.rotational_damping == pytest.approx(0.05 * p.rotational_stiffness)
        assert p.feedback_gain * p.visual_delay == pytest.approx(p.loop_gain_delay)
    for name, r in RANGES.items():  # the draws use their ranges
        values = np.array([getattr(p, name) for p in profiles])
        assert values.min() < r.low + 0.25 * (r.high - r.low) and values.max() > r.high - 0.25 * (r.high - r.low)
    assert sample_subject(3, 5) == sample_subject(3, 5)
    assert sample_subject(3, 5) != sample_subject(4, 5) and sample_subject(3, 5) != sample_subject(3, 6)
    with pytest.raises(hsc.InvalidParameter):
        sample_subject(-1, 0)
    with pytest.raises(hsc.InvalidParameter):
        dataclasses.replace(sample_subject(0, 0), stiffness=1000.0)


def test_draws_are_pinned_to_the_seed_scheme() -> None:
    """Every stored study depends on the stream seeded with (seed, subject): a changed seeding (order of
    the draws, the seed sequence) would give other people under the same numbers."""
    p = sample_subject(0, 0)
    assert (p.visual_delay, p.stiffness, p.depth_bias) == (0.27199053588004085, 355.5539656527769,
                                                           0.04288851319050832)
    q = sample_subject(7, 3)
    assert (q.visual_delay, q.stiffness, q.depth_bias) == (0.29353376952157484, 420.52206390293674,
                                                           0.011005643103605661)


def test_one_grip_level_sets_the_impedances_together() -> None:
    """Stiffness, damping and wrist stiffness share one grip draw (Van Doren 1998) with a +-0.15
    jitter each: strongly correlated with each other, not with the other draws."""
    ps = [sample_subject(s, 0) for s in range(200)]
    k = np.array([p.stiffness for p in ps])
    b = np.array([p.damping for p in ps])
    k_r = np.array([p.rotational_stiffness for p in ps])
    delay = np.array([p.visual_delay for p in ps])
    assert np.corrcoef(k, b)[0, 1] > 0.8 and np.corrcoef(k, k_r)[0, 1] > 0.8
    assert abs(np.corrcoef(k, delay)[0, 1]) < 0.2
    np.testing.assert_array_equal([p.rotational_damping for p in ps], ROTATIONAL_DAMPING_RATIO * k_r)


def test_profile_checks_its_ranges_with_a_clear_message() -> None:
    base = sample_subject(0, 0)
    quiet = dataclasses.replace(base, tremor_rms=0.0, motor_noise=0.0, cue_compliance=0.0)  # noise-free is allowed
    assert quiet.tremor_rms == 0.0
    for name, bad in (("visual_delay", 0.5), ("tremor_rms", 1e-3), ("damping", math.nan), ("comfort_fraction", 0.1)):
        with pytest.raises(hsc.InvalidParameter, match=f"SubjectProfile.{name} must be in"):
            dataclasses.replace(base, **{name: bad})
    for subject, seed in ((1.5, 0), (0, -2), (True, 0)):
        with pytest.raises(hsc.InvalidParameter, match="must be an integer >= 0"):
            sample_subject(subject, seed)  # type: ignore[arg-type]
    assert isinstance(sample_subject(0), SubjectProfile)
