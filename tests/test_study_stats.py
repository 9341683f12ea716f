"""Study statistics against scipy/statsmodels run directly, on data with known effects; degenerate
data; report and figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.contingency_tables import cochrans_q

from hsc.conditions import ALL_CONDITIONS
from hsc.study.analysis import analyze_frame
from hsc.study.design import CONDITION_NAMES
from hsc.study.figures import fig5
from hsc.study.report import _json_ready, render_report
from hsc.study.stats import (
    describe,
    friedman_success,
    rm_anova,
    shapiro_per_condition,
    study_frame,
)


def known_effects_trials(n=12, seed=0, control=8.0, arm_b=3.0, haptics=0.0, noise=2.0, success_rate=0.85):
    """Trial records (as the store returns them) from a model with known effects; shared control
    and the reactive arm B shorten the completion time, haptics does nothing."""
    rng = np.random.default_rng(seed)
    trials = []
    for s in range(n):
        offset = rng.normal(0.0, 4.0)
        for c in ALL_CONDITIONS:
            y = 30.0 + offset - control * c.shared_control - arm_b * c.reactive_b - haptics * c.haptics
            y += rng.normal(0.0, noise)
            success = bool(rng.random() < success_rate)
            trials.append({"subject": s, "condition": c.name, "practice": 0, "metrics": {
                "success": success, "completion_time": y if success else None, "duration": y,
                "path_length": 1.0 + 0.2 * offset / 4 - 0.3 * c.shared_control + rng.normal(0, 0.05),
                "collisions": int(rng.poisson(0.0 if c.reactive_b else 1.0)), "reason": "x", "seed": 0}})
    return trials


def factor_table(frame: pd.DataFrame) -> pd.DataFrame:
    """The same data with the factors coded independently of hsc.study.stats."""
    coded = frame.copy()
    coded["S"] = [("shared" if n.startswith("S") else "tele") for n in coded["condition"]]
    coded["H"] = [("cues" if "H" in n else "none") for n in coded["condition"]]
    coded["R"] = [("reactive" if n.endswith("R") else "still") for n in coded["condition"]]
    return coded


def test_anova_agrees_with_statsmodels_and_paired_t():
    frame = study_frame(known_effects_trials())
    ours = rm_anova(frame, "completion_time")
    assert ours["n_subjects"] == 12 and not ours["excluded_subjects"]
    direct = AnovaRM(factor_table(frame), "completion_time", "subject", within=["S", "H", "R"]).fit().anova_table
    names = {"control": "S", "haptics": "H", "arm_b": "R"}
    for effect in ours["effects"]:
        key = ":".join(names[f] for f in effect["effect"].split(":"))
        assert effect["F"] == pytest.approx(direct.loc[key, "F Value"], rel=1e-9)
        assert effect["p"] == pytest.approx(direct.loc[key, "Pr > F"], rel=1e-6, abs=1e-12)
        assert (effect["df1"], effect["df2"]) == (1.0, 11.0)
        F = effect["F"]
        assert effect["eta_p2"] == pytest.approx(F / (F + 11.0))
    # main effect of control = paired t-test of the subjects' S and T means: F = t^2
    means = frame.groupby(["subject", "control"])["completion_time"].mean().unstack()
    t = sps.ttest_rel(means["S"], means["T"])
    control = next(e for e in ours["effects"] if e["effect"] == "control")
    assert control["F"] == pytest.approx(t.statistic**2, rel=1e-9)
    assert control["p"] == pytest.approx(t.pvalue, rel=1e-6)
    # partial eta squared from sums of squares: SS_effect / (SS_effect + SS_error)
    diff = (means["S"] - means["T"]).to_numpy()
    ss_effect = len(diff) * diff.mean() ** 2
    ss_error = ((diff - diff.mean()) ** 2).sum()
    assert control["eta_p2"] == pytest.approx(ss_effect / (ss_effect + ss_error), rel=1e-9)


def test_known_effects_detected_null_effect_mostly_not():
    significant_null = 0
    for seed in range(20):
        result = rm_anova(study_frame(known_effects_trials(seed=seed)), "completion_time")
        by_name = {e["effect"]: e for e in result["effects"]}
        assert by_name["control"]["significant"] and by_name["control"]["p"] < 1e-6
        assert by_name["arm_b"]["significant"]
        significant_null += bool(by_name["haptics"]["significant"])
        levels = result["level_means"]
        assert levels["control"]["S"] < levels["control"]["T"] and levels["arm_b"]["R"] < levels["arm_b"]["still"]
    assert significant_null <= 3  # alpha = 0.05: about 1 of 20 expected


def test_friedman_cochran_shapiro_and_ci_agree_with_scipy():
    frame = study_frame(known_effects_trials(n=15, seed=3, success_rate=0.7))
    table = frame.pivot(index="subject", columns="condition", values="success")[list(CONDITION_NAMES)]
    ours = friedman_success(frame)
    direct = sps.friedmanchisquare(*table.to_numpy().T)
    assert ours["statistic"] == pytest.approx(direct.statistic) and ours["p"] == pytest.approx(direct.pvalue)
    assert ours["df"] == 7 and ours["n"] == 15
    q = analyze_frame(frame)["cochran_q"]
    assert q["statistic"] == pytest.approx(cochrans_q(table.to_numpy().astype(int)).statistic)
    for row in shapiro_per_condition(frame, "path_length"):
        values = frame.loc[frame["condition"] == row["condition"], "path_length"]
        res = sps.shapiro(values)
        assert row["W"] == pytest.approx(res.statistic) and row["p"] == pytest.approx(res.pvalue)
        assert row["normal"] == (res.pvalue >= 0.05)
    for row in describe(frame, "path_length"):
        values = frame.loc[frame["condition"] == row["condition"], "path_length"].to_numpy()
        low, high = sps.t.interval(0.95, len(values) - 1, loc=values.mean(), scale=sps.sem(values))
        assert row["ci_low"] == pytest.approx(low) and row["ci_high"] == pytest.approx(high)
        assert row["mean"] == pytest.approx(values.mean())


def test_failed_trials_completion_time_policies():
    trials = known_effects_trials(n=6, seed=1, success_rate=0.8)
    failed = sum(not t["metrics"]["success"] for t in trials)
    assert failed > 0
    frame = study_frame(trials)  # default: the failed trial's duration
    assert frame["completion_time"].notna().all() and frame["completion_substituted"].sum() == failed
    result = analyze_frame(frame)
    assert result["anova"]["completion_time"]["n_subjects"] == 6
    assert any("unsuccessful" in note for note in result["notes"])
    excluded = rm_anova(study_frame(trials, failed_time="exclude"), "completion_time")
    assert excluded["n_subjects"] < 6 and excluded["excluded_subjects"]
    assert "left out" in excluded["notes"][0]


def test_degenerate_data_gives_notes_not_crashes():
    trials = known_effects_trials(n=5, seed=2, success_rate=1.0)
    for t in trials:
        t["metrics"]["collisions"] = 0  # no collisions at all
        cond = next(c for c in ALL_CONDITIONS if c.name == t["condition"])
        t["metrics"]["path_length"] = 1.0 + t["subject"] - 0.5 * cond.shared_control  # no noise at all
    frame = study_frame(trials)
    result = analyze_frame(frame)
    assert result["friedman"]["statistic"] is None and "undefined" in result["friedman"]["note"]
    collisions = result["anova"]["collisions"]
    assert collisions["effects"] == [] and "no variation" in collisions["notes"][0]
    assert all(r["W"] is None and "all values equal" in r["note"] for r in result["shapiro"]["collisions"])
    exact = {e["effect"]: e for e in result["anova"]["path_length"]["effects"]}
    assert exact["control"]["F"] == math.inf and exact["control"]["significant"] and exact["control"]["note"]
    assert exact["haptics"]["F"] is None and "undefined" in exact["haptics"]["note"]
    one = rm_anova(frame[frame["subject"] == 0], "completion_time")
    assert one["effects"] == [] and "fewer than two" in one["notes"][-1]
    text = render_report(result, [])
    assert "no variation" in text and "inf" in text
    json.dumps(_json_ready(result), allow_nan=False)  # strict JSON
    assert analyze_frame(study_frame([]))["n_subjects"] == 0


def test_ratings_enter_the_analysis_and_fig5(tmp_path):
    trials = known_effects_trials(n=8, seed=4)
    rng = np.random.default_rng(0)
    ratings = [{"subject": s, "condition": c.name,
                "effectiveness": float(np.clip(round(10 + 5 * c.shared_control + 3 * c.haptics + rng.normal(0, 2)),
                                               1, 22))}
               for s in range(8) for c in ALL_CONDITIONS]
    result = analyze_frame(study_frame(trials, ratings))
    assert result["has_ratings"]
    effectiveness = {e["effect"]: e for e in result["anova"]["effectiveness"]["effects"]}
    assert effectiveness["control"]["significant"] and effectiveness["haptics"]["significant"]
    assert "effectiveness" in result["shapiro"] and "effectiveness" in result["descriptives"]
    written = fig5(result, tmp_path)
    assert sorted(p.name for p in written) == ["fig5.pdf", "fig5.png", "fig5.svg"]
    assert "(d) perceived effectiveness" in (tmp_path / "fig5.svg").read_text()
    report = render_report(result, [p.name for p in written])
    assert "### perceived effectiveness" in report and "F(1, 7)" in report
