"""Figures like the paper's Fig. 5: per condition, the mean with its 95 % confidence interval and
every subject's value, of (a) collisions, (b) completion time, (c) linear motion and (d)
perceived effectiveness (when ratings exist), with the significant effects of the analysis plan's
primary tests (Holm) marked.

Written as vector PDF and SVG with real text (fonts embedded as TrueType, text kept as text) and
a 300 dpi PNG, through matplotlib's Agg backend (hsc.plot_style). Intervals: with the subjects'
values at hand, a percentile bootstrap of the mean over subjects (10,000 resamples, fixed seed),
which cannot leave the range of the data, so counts, times and lengths never get an interval
below zero (the Student-t interval of stats.json does with few subjects or skewed counts: with
N = 2 its half-width is 12.7 standard errors); without them, the Student-t interval of
stats.json. Only panels with data are drawn.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hsc.plot_style import save_figure, style
from hsc.study.stats import METRIC_LABELS

FIG5_METRICS: tuple[str, ...] = ("collisions", "completion_time", "path_length", "effectiveness")
FIG5_STEM = "fig5"
COUNT_METRICS = frozenset({"collisions"})
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 5


def bootstrap_ci(values: np.ndarray, confidence: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES,
                 seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values`` (1-D); (nan, nan) without data."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, values.size, size=(resamples, values.size))].mean(axis=1)
    tail = 50.0 * (1.0 - confidence)
    return float(np.percentile(means, tail)), float(np.percentile(means, 100.0 - tail))


MARKS_PER_LINE = 38  # [characters] longer lists of marks go one effect per line (panels sit side by side)


def _significance(stats: dict[str, Any], metric: str) -> str:
    """The significant effects, e.g. "control ***, arm B *", or "" (none or no test): those of the
    analysis plan's primary test of ``metric`` by their Holm p (hsc.study.planned), or without a
    planned analysis of it the ANOVA's; one effect per line when they do not fit over a panel."""
    planned = (stats.get("planned") or {}).get("primary", {}).get("metrics", {}).get(metric)
    rows = [{**r, "p": r.get("p_holm")} for r in planned["tests"]] if planned and planned.get("tests") else \
        stats.get("anova", {}).get(metric, {}).get("effects", [])
    marks = []
    for row in rows:
        p = row.get("p")
        if p is None or not row.get("significant"):
            continue
        stars = "***" if p < 0.001 else "**" if p < 0.01 else "*"
        marks.append(f"{row.get('label', row.get('effect'))} {stars}")
    joined = ", ".join(marks)
    return joined if len(joined) <= MARKS_PER_LINE else "\n".join(marks)


def _subject_values(frame: Any, metric: str, condition: str) -> np.ndarray:
    if frame is None or metric not in frame:
        return np.zeros(0)
    rows = frame.loc[frame["condition"] == condition, metric]
    return rows.dropna().to_numpy(dtype=float)


def panel_intervals(rows: list[dict[str, Any]], metric: str, frame: Any = None
                    ) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(conditions, means, interval bottoms, interval tops) of one Fig. 5 panel (module docstring)."""
    names = [r["condition"] for r in rows]
    means = np.array([r["mean"] if r["mean"] is not None else math.nan for r in rows], dtype=float)
    lows, highs = np.empty(len(rows)), np.empty(len(rows))
    for k, (name, row, mean) in enumerate(zip(names, rows, means, strict=True)):
        if frame is not None:
            lows[k], highs[k] = bootstrap_ci(_subject_values(frame, metric, name))
        else:
            lows[k] = row["ci_low"] if row["ci_low"] is not None else mean
            highs[k] = row["ci_high"] if row["ci_high"] is not None else mean
    return names, means, lows, highs


def fig5(stats: dict[str, Any], folder: str | Path, stem: str = FIG5_STEM, frame: Any = None) -> list[Path]:
    """Draw the Fig. 5 panels present in ``stats["descriptives"]`` (per-subject points from ``frame``,
    :func:`hsc.study.stats.study_frame`); returns the written files (PDF, SVG, PNG)."""
    plt = style()
    descriptives = stats.get("descriptives", {})
    metrics = [m for m in FIG5_METRICS if any(r["mean"] is not None for r in descriptives.get(m, []))]
    if not metrics:
        return []
    ncols = 2 if len(metrics) > 1 else 1
    nrows = math.ceil(len(metrics) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols, 2.7 * nrows), squeeze=False,
                             constrained_layout=True)
    rng = np.random.default_rng(0)  # jitter of the subject points only
    for k, (ax, metric) in enumerate(zip(axes.flat, metrics, strict=False)):
        names, means, lows, highs = panel_intervals(descriptives[metric], metric, frame)
        x = np.arange(len(names))
        colors = ["tab:blue" if name.startswith("S") else "tab:orange" for name in names]
        bars = ax.bar(x, means, color=colors, alpha=0.55, edgecolor="black", linewidth=0.5, width=0.7)
        for bar, name in zip(bars, names, strict=True):
            bar.set_hatch("///" if "H" in name else "")
        ax.errorbar(x, means, yerr=[np.nan_to_num(means - lows), np.nan_to_num(highs - means)], fmt="none",
                    ecolor="black", capsize=3, lw=0.9)
        for i, name in enumerate(names):
            values = _subject_values(frame, metric, name)
            if values.size:
                ax.scatter(i + rng.uniform(-0.22, 0.22, values.size), values, s=7, color="black", alpha=0.55,
                           linewidths=0, zorder=3)
        ax.set_xticks(x, names)
        ax.set_ylabel(METRIC_LABELS.get(metric, metric))
        if metric in COUNT_METRICS:
            ax.set_ylim(bottom=0.0)
        title = f"({chr(ord('a') + k)}) {METRIC_LABELS.get(metric, metric).split(' [')[0]}"
        marks = _significance(stats, metric)
        ax.set_title(title + (f"\n{marks}" if marks else ""), fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    for ax in list(axes.flat)[len(metrics):]:
        fig.delaxes(ax)
    n = stats.get("n_subjects", "?")
    interval = "bootstrap 95 % CI" if frame is not None else "Student-t 95 % CI"
    planned = bool((stats.get("planned") or {}).get("primary", {}).get("metrics"))
    source = "planned tests, Holm" if planned else "RM-ANOVA"
    fig.suptitle(f"Mean, {interval} and subjects (N = {n}); blue: shared control, orange: teleoperation, "
                 f"hatched: haptic cues; * p < .05, ** p < .01, *** p < .001 ({source})", fontsize=7)
    written = save_figure(fig, Path(folder) / stem)
    plt.close(fig)
    return written


AUTONOMY_STEM = "fig_autonomy"


def autonomy_figure(stats: dict[str, Any], frame: Any, folder: str | Path, stem: str = AUTONOMY_STEM) -> list[Path]:
    """Completion time per autonomy level in each S condition: mean, bootstrap 95 % interval and every
    subject's value (``frame``: the study frame of every level, column ``autonomy``); [] without the
    autonomy section."""
    section = stats.get("autonomy")
    if not section or frame is None or "completion_time" not in frame:
        return []
    levels = list(section["levels"])
    conditions = [entry["condition"] for entry in section["conditions"]]
    if not conditions:
        return []
    plt = style()
    width = 0.8 / len(levels)
    fig, ax = plt.subplots(figsize=(max(3.4, 1.1 * len(conditions) * len(levels) ** 0.5 + 1.6), 2.9),
                           constrained_layout=True)
    rng = np.random.default_rng(0)  # jitter of the subject points only
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, level in enumerate(levels):
        x = np.arange(len(conditions)) + (j - (len(levels) - 1) / 2) * width
        cells = [frame.loc[(frame["condition"] == c) & (frame["autonomy"] == level), "completion_time"]
                 .dropna().to_numpy(dtype=float) for c in conditions]
        means = np.array([v.mean() if v.size else math.nan for v in cells])
        intervals = np.array([bootstrap_ci(v) for v in cells]).reshape(len(cells), 2)
        color = colors[j % len(colors)]
        ax.bar(x, means, width=width * 0.9, color=color, alpha=0.55, edgecolor="black", linewidth=0.5, label=level)
        ax.errorbar(x, means, yerr=[np.nan_to_num(means - intervals[:, 0]), np.nan_to_num(intervals[:, 1] - means)],
                    fmt="none", ecolor="black", capsize=2, lw=0.8)
        for xi, values in zip(x, cells, strict=True):
            if values.size:
                ax.scatter(xi + rng.uniform(-0.3, 0.3, values.size) * width, values, s=6, color="black",
                           alpha=0.55, linewidths=0, zorder=3)
    ax.set_xticks(np.arange(len(conditions)), conditions)
    ax.set_ylabel(METRIC_LABELS["completion_time"])
    ax.set_ylim(bottom=0.0)
    ax.grid(axis="y", alpha=0.3)
    # beside the axes: a timed-out trial's point sits at the timeout, at the top right of the data
    ax.legend(title="autonomy", fontsize=6, title_fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0),
              frameon=False)
    n = stats.get("n_subjects", "?")
    ax.set_title(f"Completion time per autonomy level (N = {n}; mean, bootstrap 95 % CI, subjects)", fontsize=7)
    written = save_figure(fig, Path(folder) / stem)
    plt.close(fig)
    return written
