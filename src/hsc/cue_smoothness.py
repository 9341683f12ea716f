"""How smooth a trial's force cue is: the measures behind the "no limit cycle" targets.

All functions are pure and take the logged series at the control rate: the translational cue
``f`` (N, 3) [N] in the master frame, the clutch flags (N,) and the tick times (N,) [s].

* :func:`high_frequency_share`: share of the cue's AC power above ``cutoff`` (5 Hz): periodogram
  of each axis with its mean removed, Hann window, summed over the axes. A limit cycle of the
  sampled haptic loop (10-14 Hz, docs/control.md) puts most of the power there; an operator's
  strokes (below 2 Hz) do not.
* :func:`engaged` marks the ticks where the operator holds the coupling: not clutched and past
  the fade-in after the last release (while clutched the cue is off by the operator's choice).
* :func:`bridge` replaces the other ticks by straight lines between engaged ones, so the
  clutch's own steps do not count as high-frequency power.
* :func:`stroke_variation`: per unclutched stretch (stroke), the total variation of |f| over the
  stroke's own range, summed over the strokes: 1 for a cue monotone within each stroke, growing
  with every reversal inside one; the whole-trial :func:`variation_over_range` counts a long
  trial's many strokes against one range.
"""

from __future__ import annotations

import numpy as np

HIGH_FREQUENCY = 5.0  # [Hz] the limit-cycle band starts here
FADE_IN = 0.2  # [s] the trial fades the cue in after a clutch release (docs/human-model.md)


def high_frequency_share(f: np.ndarray, dt: float, cutoff: float = HIGH_FREQUENCY) -> tuple[float, np.ndarray,
                                                                                             np.ndarray]:
    """(share above ``cutoff`` of the AC power, frequencies [Hz], power per frequency) of f (N, 3)."""
    f = np.asarray(f, dtype=float)
    n = f.shape[0]
    if n < 16:
        return 0.0, np.zeros(0), np.zeros(0)
    x = f - f.mean(axis=0)
    window = np.hanning(n)[:, None]
    spectrum = (np.abs(np.fft.rfft(x * window, axis=0)) ** 2).sum(axis=1)
    freq = np.fft.rfftfreq(n, dt)
    total = float(spectrum[1:].sum())
    share = float(spectrum[freq > cutoff].sum() / total) if total > 1e-18 else 0.0
    return share, freq, spectrum


def engaged(t: np.ndarray, clutch: np.ndarray, fade_in: float = FADE_IN) -> np.ndarray:
    """(N,) bool: unclutched and more than ``fade_in`` seconds after the last clutched tick."""
    t = np.asarray(t, dtype=float)
    clutch = np.asarray(clutch, dtype=bool)
    last = np.where(clutch, t, -np.inf)
    last = np.maximum.accumulate(last)  # time of the latest clutched tick so far
    return ~clutch & (t - last > fade_in)


def bridge(f: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """f (N, k) with the ticks outside ``mask`` replaced by straight lines between those inside."""
    f = np.asarray(f, dtype=float)
    held = np.flatnonzero(mask)
    if held.size < 2:
        return f.copy()
    ticks = np.arange(f.shape[0])
    return np.column_stack([np.interp(ticks, held, f[held, i]) for i in range(f.shape[1])])


def variation_over_range(magnitude: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Total variation of ``magnitude`` over tick pairs both in ``mask`` (all if None), over its range."""
    magnitude = np.asarray(magnitude, dtype=float)
    if magnitude.size < 2:
        return 0.0
    steps = np.abs(np.diff(magnitude))
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        steps = steps[mask[1:] & mask[:-1]]
    span = float(magnitude.max() - magnitude.min())
    return float(steps.sum()) / span if span > 1e-9 else 0.0


def stroke_variation(magnitude: np.ndarray, mask: np.ndarray) -> float:
    """Sum over the stretches of consecutive ticks in ``mask`` of their total variation, over the
    sum of their ranges (0 when the cue never changes)."""
    magnitude = np.asarray(magnitude, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    variation = span = 0.0
    for a, b in zip(starts, ends, strict=True):
        if b - a > 1:
            segment = magnitude[a:b]
            variation += float(np.abs(np.diff(segment)).sum())
            span += float(segment.max() - segment.min())
    return variation / span if span > 1e-9 else 0.0


def cue_smoothness(t: np.ndarray, f: np.ndarray, clutch: np.ndarray, fade_in: float = FADE_IN) -> dict[str, float]:
    """The trial's cue measures: ``hf_share`` (clutch bridged), ``tv_per_stroke`` and
    ``tv_over_range`` (engaged ticks), with f (N, 3) the translational cue."""
    t = np.asarray(t, dtype=float)
    f = np.asarray(f, dtype=float)[:, :3]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.01
    mask = engaged(t, clutch, fade_in)
    magnitude = np.linalg.norm(f, axis=1)
    return {"hf_share": high_frequency_share(bridge(f, mask), dt)[0] if mask.sum() >= 2 else 0.0,
            "tv_per_stroke": stroke_variation(magnitude, mask),
            "tv_over_range": variation_over_range(magnitude, mask)}
