"""The cue-smoothness measures (hsc.cue_smoothness) on signals whose answers are known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hsc.cue_smoothness import (
    bridge,
    cue_smoothness,
    engaged,
    high_frequency_share,
    stroke_variation,
    variation_over_range,
)

DT = 0.01


def test_a_limit_cycle_is_high_frequency_and_a_stroke_is_not():
    t = np.arange(0.0, 4.0, DT)
    cycle = np.column_stack([5.0 + 3.0 * np.sin(2 * np.pi * 11.0 * t), np.zeros_like(t), np.zeros_like(t)])
    stroke = np.column_stack([2.0 * np.sin(2 * np.pi * 0.5 * t) ** 2, np.zeros_like(t), np.zeros_like(t)])
    assert high_frequency_share(cycle, DT)[0] > 0.95
    assert high_frequency_share(stroke, DT)[0] < 0.01
    # the cutoff is a parameter: an 11 Hz cycle is all below a 20 Hz cutoff
    assert high_frequency_share(cycle, DT, cutoff=20.0)[0] < 0.05


def test_engaged_leaves_out_the_clutch_and_the_fade_in_after_it():
    t = np.arange(10) * 0.1
    clutch = np.array([0, 0, 1, 1, 0, 0, 0, 0, 0, 0], dtype=bool)
    # last clutched tick at 0.3 s; with a 0.2 s fade-in the ticks at 0.4 and 0.5 are still fading
    expected = np.array([1, 1, 0, 0, 0, 0, 1, 1, 1, 1], dtype=bool)
    np.testing.assert_array_equal(engaged(t, clutch, fade_in=0.2 + 1e-9), expected)
    np.testing.assert_array_equal(engaged(t, np.zeros(10, dtype=bool)), np.ones(10, dtype=bool))


def test_bridge_draws_straight_lines_over_the_masked_ticks():
    f = np.array([[0.0], [9.0], [9.0], [3.0]])
    np.testing.assert_allclose(bridge(f, np.array([True, False, False, True])), [[0.0], [1.0], [2.0], [3.0]])


def _three_strokes(reverse_in_second: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """|f|: 0 -> 2 N ramps in three strokes of 11 ticks, 5 clutched ticks (zero cue) between."""
    ramp = np.linspace(0.0, 2.0, 11)
    second = np.concatenate([ramp[:6], ramp[4::-1]]) if reverse_in_second else ramp  # up to 1 N and back
    gap = np.zeros(5)
    magnitude = np.concatenate([ramp, gap, second, gap, ramp])
    assert magnitude.size == 43
    mask = np.concatenate([np.ones(11), np.zeros(5), np.ones(11), np.zeros(5), np.ones(11)]).astype(bool)
    return magnitude, mask


def test_stroke_variation_is_one_for_monotone_strokes_and_counts_reversals():
    magnitude, mask = _three_strokes()
    assert stroke_variation(magnitude, mask) == pytest.approx(1.0)
    # whole-trial: 3 strokes of TV 2 against one range of 2
    assert variation_over_range(magnitude, mask) == pytest.approx(3.0)
    assert variation_over_range(magnitude) == pytest.approx(5.0)  # 3 ramps and the 2 drops at the clutch
    magnitude, mask = _three_strokes(reverse_in_second=True)
    # strokes: TV 2, 2 (1 N up and back down), 2 over ranges 2, 1, 2
    assert stroke_variation(magnitude, mask) == pytest.approx(6.0 / 5.0)


def test_cue_smoothness_of_a_trial_like_series():
    t = np.arange(0.0, 6.0, DT)
    clutch = (t > 2.0) & (t < 2.5)
    f = np.zeros((t.size, 3))
    f[:, 1] = np.where(clutch, 0.0, 1.5 * np.clip(np.sin(np.pi * t / 2.0), 0.0, None))
    calm = cue_smoothness(t, f, clutch)
    assert calm["hf_share"] < 0.01 and calm["tv_per_stroke"] == pytest.approx(2.0, abs=0.01)  # one hump a stroke
    f[:, 0] = np.where(clutch, 0.0, 0.8 * np.sin(2 * np.pi * 12.0 * t))  # a 12 Hz limit cycle on x
    cycling = cue_smoothness(t, f, clutch)
    assert cycling["hf_share"] > 0.3 and cycling["tv_per_stroke"] > 10.0
