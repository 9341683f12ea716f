"""Publication figures: vector files with real text, 300 dpi bitmaps, Fig. 5 with subjects, honest
intervals and significance marks, Fig. 6 with the trial's phases shaded."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from hsc.study.analysis import analyze_frame
from hsc.study.figures import bootstrap_ci, fig5, panel_intervals
from hsc.study.stats import study_frame
from hsc.trial_io import plot_trial


def _trials(n=10, seed=1):
    """Collisions: rare counts (mostly 0, some 1-2); completion time with a control effect."""
    rng = np.random.default_rng(seed)
    from hsc.conditions import ALL_CONDITIONS

    trials = []
    for s in range(n):
        for c in ALL_CONDITIONS:
            collisions = int(rng.random() < (0.4 if not c.reactive_b else 0.05)) * int(rng.integers(1, 3))
            time_needed = 12.0 + (0.0 if c.shared_control else 6.0) + rng.normal(0, 1.0)
            trials.append({"subject": s, "condition": c.name, "practice": 0, "status": "done",
                           "metrics": {"success": True, "completion_time": time_needed, "collisions": collisions,
                                       "path_length": 1.0 + 0.1 * rng.normal(), "duration": time_needed}})
    return trials


def test_count_interval_never_below_zero_and_covers_the_mean():
    values = np.array([0, 0, 0, 0, 1, 0, 0, 2, 0, 0], dtype=float)
    lo, hi = bootstrap_ci(values)
    assert 0.0 <= lo <= values.mean() <= hi <= values.max()
    # the Student-t interval of the same data goes below zero: the reason for the bootstrap
    from scipy import stats as sps

    half = sps.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / np.sqrt(values.size)
    assert values.mean() - half < 0.0
    assert bootstrap_ci(np.zeros(5)) == (0.0, 0.0)


def test_fig5_has_subjects_real_text_marks_and_no_empty_panel(tmp_path):
    frame = study_frame(_trials())
    stats = analyze_frame(frame)
    written = fig5(stats, tmp_path, frame=frame)
    assert sorted(p.suffix for p in written) == [".pdf", ".png", ".svg"]
    svg = (tmp_path / "fig5.svg").read_text()
    # text stays text (not outlined paths), three panels (no ratings: no empty fourth one)
    assert "<text" in svg and "(a) collisions" in svg and "(c) linear motion" in svg and "(d)" not in svg
    control = next(e for e in stats["anova"]["completion_time"]["effects"] if e["effect"] == "control")
    assert control["significant"] and "control (T vs S) ***" in svg
    assert b"/FontFile2" in (tmp_path / "fig5.pdf").read_bytes()  # TrueType embedded: selectable text
    dpi = Image.open(tmp_path / "fig5.png").info["dpi"]
    assert dpi[0] == pytest.approx(300, abs=1)
    # every subject's value is drawn: 8 conditions x 10 subjects per panel, 3 panels
    assert svg.count('id="PathCollection_') >= 3 * 8


def test_fig6_shades_mode_phase_gripper_and_collisions(tmp_path):
    n = 400
    t = np.arange(n) * 0.01
    series = {
        "t": t, "d_min": 0.2 + 0.05 * np.sin(t), "H": 0.01 + 0.005 * np.cos(t),
        "f_m": np.column_stack([np.sin(t), np.zeros(n), np.zeros(n), np.zeros((n, 3))]),
        "speed_b": 0.01 * np.ones(n), "mode": np.where(t < 2.0, "far", "near"),
        "phase": np.where(t < 1.0, "APPROACH", np.where(t < 3.0, "ALIGN", "LIFT")),
        "gripper_closed": t > 3.2, "clutch": (t > 0.5) & (t < 0.8), "collisions": (t > 2.5).astype(int),
    }
    written = plot_trial(series, tmp_path / "trial.png", title="SHR subject 0 seed 0")
    svg = (tmp_path / "trial.svg").read_text()
    for word in ("near phase", "gripper closed", "clutch", "collision", "APPROACH", "ALIGN", "LIFT",
                 "d_min [m]", "H [J]", "|f_m| [N]"):
        assert word in svg, word
    assert (tmp_path / "trial.png").exists() and (tmp_path / "trial.pdf").exists()
    assert Image.open(tmp_path / "trial.png").info["dpi"][0] == pytest.approx(300, abs=1)
    assert written == tmp_path / "trial.png"


def test_fig5_intervals_stay_non_negative_with_two_subjects():
    """With N = 2 the Student-t interval of stats.json spans 12.7 standard errors and goes below zero;
    the figure's intervals (bootstrap over the subjects) stay inside the data."""
    frame = study_frame(_trials(n=2, seed=3))
    stats = analyze_frame(frame)
    for metric in ("collisions", "completion_time", "path_length"):
        rows = stats["descriptives"][metric]
        names, means, lows, highs = panel_intervals(rows, metric, frame)
        assert np.all(lows >= 0.0) and np.all(lows <= means + 1e-12) and np.all(highs >= means - 1e-12), metric
        for name, lo, hi in zip(names, lows, highs, strict=True):
            values = frame.loc[frame["condition"] == name, metric].dropna().to_numpy(dtype=float)
            assert values.min() - 1e-12 <= lo and hi <= values.max() + 1e-12
    t_low = min(r["ci_low"] for r in stats["descriptives"]["completion_time"] if r["ci_low"] is not None)
    assert t_low < 0.0  # what the figure would have drawn with the t interval
