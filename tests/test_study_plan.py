"""The analysis plan fixed before the data (hsc.study.plan, hsc.study.planned, report_plan): its
format and one-line refusals, its record in a study folder, the refusal of a change once trials are
done unless asked for (and the record of every change), and the analysis that follows it (the
declared tests under both failed-trial rules, Holm over each declared family, the one declared
post-hoc test, p = 0 kept)."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_cli_errors import one_line_error

from hsc.cli import main
from hsc.conditions import ALL_CONDITIONS
from hsc.study import StudyStore, analyze_folder, run_study
from hsc.study.plan import PLAN_FILE, AnalysisPlanError, default_plan, load_plan, parse_plan, plan_hash
from hsc.study.planned import planned_section
from hsc.study.report_plan import render_planned
from hsc.study.robust import holm
from hsc.study.stats import factor_levels

SYNTHETIC = "hsc.study.synthetic:synthetic_trial"
NAMES = [c.name for c in ALL_CONDITIONS]
DEFAULT_TEXT = default_plan().text
POSTHOC_METRICS = 'metrics = ["completion_time", "path_length", "collisions"]'


def plan_text(**replace: str) -> str:
    """The default plan with some lines replaced (key: the line's start, value: the new line)."""
    lines = DEFAULT_TEXT.splitlines()
    for start, line in replace.items():
        hits = [i for i, old in enumerate(lines) if old.startswith(start)]
        assert len(hits) == 1, start
        lines[hits[0]] = line
    return "\n".join(lines) + "\n"


def write_plan(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def make_study(folder: Path, subjects: int = 4, plan: Path | None = None, timeout: float = 120.0) -> None:
    summary = run_study(folder, subjects, trial_fn=SYNTHETIC, executor="serial", progress=False, plan=plan,
                        timeout=timeout)
    assert summary.complete


# --------------------------------------------------------------------------- the format


def test_default_plan_declares_one_primary_test_per_metric() -> None:
    plan = default_plan()
    assert plan.primary == {"completion_time": "art", "path_length": "art", "collisions": "count_model",
                            "success": "cochran_q"}
    assert (plan.failed_primary, plan.failed_secondary) == ("duration", "exclude")
    assert plan.failed_metrics == ("completion_time", "path_length")
    assert plan.posthoc_test == "wilcoxon" and plan.alpha == 0.05
    assert (plan.effects_family, plan.posthoc_family) == ("metric", "metric")
    assert plan.sha256 == plan_hash(DEFAULT_TEXT) and len(plan.sha256) == 64


@pytest.mark.parametrize(("text", "message"), [
    ("plan_version = 1\nalpha = [", "is not valid TOML"),
    (plan_text(alpha="alpha = 0"), "alpha is 0; it must be a number strictly between 0 and 1"),
    (plan_text(alpha="alpha = 1.5"), "alpha is 1.5"),
    (plan_text(alpha='alpha = "0.05"'), "alpha is '0.05'"),
    (plan_text(alpha="alpha = true"), "alpha is True"),
    (plan_text(alpha="alpha = nan"), "alpha is nan"),
    (plan_text(plan_version="plan_version = 2"), "plan_version is 2; this hsc reads plan_version = 1"),
    (plan_text(success='speed = "art"'), "unknown metric 'speed' in [primary]"),
    (plan_text(success='success = "art"'), "the primary test of success is 'art'; valid: cochran_q, friedman"),
    (plan_text(collisions='collisions = "ttest"'), "the primary test of collisions is 'ttest'"),
    (plan_text(test='test = "both"'), "posthoc.test is 'both'; valid: wilcoxon, t"),
    (plan_text(secondary='secondary = "duration"'), "failed_trials.secondary must be the other rule"),
    (plan_text(primary='primary = "timeout"'), "failed_trials.primary is 'timeout'; valid: duration, exclude"),
    (DEFAULT_TEXT.replace(POSTHOC_METRICS, 'metrics = ["completion_time", "speed"]'), "posthoc.metrics names 'speed'"),
    (DEFAULT_TEXT.replace(POSTHOC_METRICS, 'metrics = ["success"]'), "posthoc.metrics names 'success'"),
    (plan_text(effects='effects = "everything"'), "families.effects is 'everything'; valid: metric, study"),
    ("seed = 3\n" + DEFAULT_TEXT, "unknown key 'seed'"),
    (DEFAULT_TEXT + "\nseed = 3\n", "unknown key families.seed (valid: effects, posthoc)"),
    (DEFAULT_TEXT.replace('metrics = ["completion_time", "path_length"]', 'metrics = ["path_length"]'),
     "failed_trials.metrics must name completion_time"),
    (DEFAULT_TEXT.replace("[families]", "[familes]"), "unknown key 'familes'"),
])
def test_malformed_plans_are_refused_in_one_line(text: str, message: str) -> None:
    with pytest.raises(AnalysisPlanError) as info:
        parse_plan(text, "p.toml")
    assert message in str(info.value) and "\n" not in str(info.value)
    assert str(info.value).startswith("analysis plan p.toml: ")


def test_cli_refuses_a_bad_plan_before_making_a_folder(tmp_path, capsys) -> None:
    bad = write_plan(tmp_path / "bad.toml", plan_text(alpha="alpha = -0.05"))
    folder = tmp_path / "study"
    line = one_line_error(capsys, ["study", "--subjects", "2", "--out", str(folder), "--trial-fn", SYNTHETIC,
                                   "--no-progress", "--executor", "serial", "--plan", str(bad)])
    assert "alpha is -0.05" in line and not folder.exists()
    line = one_line_error(capsys, ["study", "--subjects", "2", "--out", str(folder), "--trial-fn", SYNTHETIC,
                                   "--plan", str(tmp_path / "missing.toml")])
    assert "cannot read the analysis plan" in line and not folder.exists()
    line = one_line_error(capsys, ["study", "import", str(tmp_path / "real"), "--plan", str(bad)])
    assert "alpha is -0.05" in line and not (tmp_path / "real").exists()


# --------------------------------------------------------------------------- the folder's record


def test_study_writes_its_plan_and_refuses_a_change_once_trials_are_done(tmp_path, capsys) -> None:
    custom = write_plan(tmp_path / "custom.toml", plan_text(test='test = "t"'))
    other = write_plan(tmp_path / "other.toml", plan_text(alpha="alpha = 0.01"))
    folder = tmp_path / "study"
    make_study(folder, 2, plan=custom)
    assert (folder / PLAN_FILE).read_text() == custom.read_text()
    with StudyStore.open(folder) as store:
        (row,) = store.plan_history()
        assert row["sha256"] == plan_hash(custom.read_text()) and row["trials_done"] == 0
        assert row["previous_sha256"] is None and row["reason"] == "fixed when the folder was created"
    base = ["study", "--subjects", "2", "--out", str(folder), "--trial-fn", SYNTHETIC, "--no-progress",
            "--executor", "serial"]
    assert main([*base, "--plan", str(custom)]) == 0  # the same plan: resumes
    assert main(base) == 0  # no plan given: the folder's
    capsys.readouterr()
    line = one_line_error(capsys, [*base, "--plan", str(other)])
    assert "has 16 done trials" in line and "--replace-plan FILE --plan-change-reason TEXT" in line
    with StudyStore.open(folder) as store:
        assert len(store.plan_history()) == 1 and store.folder_plan().posthoc_test == "t"
    assert (folder / PLAN_FILE).read_text() == custom.read_text()


def test_a_plan_may_change_freely_before_the_first_trial(tmp_path) -> None:
    other = load_plan(write_plan(tmp_path / "other.toml", plan_text(alpha="alpha = 0.01")))
    folder = tmp_path / "real"
    assert main(["study", "import", str(folder)]) == 0  # the folder and its default plan, no data yet
    with StudyStore.create_imported(folder, "test", other) as store:
        history = store.plan_history()
        assert [h["sha256"] for h in history] == [default_plan().sha256, other.sha256]
        assert history[1]["trials_done"] == 0 and history[1]["previous_sha256"] == default_plan().sha256
    assert load_plan(folder / PLAN_FILE).alpha == 0.01


def test_replacing_the_plan_after_the_data_is_explicit_and_recorded(tmp_path, capsys) -> None:
    folder = tmp_path / "study"
    make_study(folder, 3)
    other = write_plan(tmp_path / "other.toml", plan_text(test='test = "t"'))
    line = one_line_error(capsys, ["analyze", str(folder), "--replace-plan", str(other)])
    assert "--replace-plan needs --plan-change-reason" in line
    line = one_line_error(capsys, ["analyze", str(folder), "--plan-change-reason", "why"])
    assert "--plan-change-reason goes with --replace-plan" in line
    assert main(["analyze", str(folder), "--replace-plan", str(other), "--plan-change-reason",
                 "reviewer asked for the parametric post-hoc test"]) == 0
    with StudyStore.open(folder) as store:
        first, change = store.plan_history()
    assert change["previous_sha256"] == first["sha256"] == default_plan().sha256
    assert change["sha256"] == plan_hash(other.read_text()) and change["trials_done"] == 24
    assert change["reason"] == "reviewer asked for the parametric post-hoc test"
    assert (folder / PLAN_FILE).read_text() == other.read_text()
    report = (folder / "report.md").read_text()
    assert "**Plan changed after the data.**" in report
    assert (f"| {change['recorded']} | `{first['sha256'][:16]}` | `{change['sha256'][:16]}` | 24 | reviewer asked "
            "for the parametric post-hoc test |") in report
    stats = json.loads((folder / "stats.json").read_text())
    assert stats["plan"]["fixed_before_data"] is False and stats["plan"]["sha256"] == change["sha256"]
    # the same plan again changes nothing
    assert main(["analyze", str(folder), "--replace-plan", str(other), "--plan-change-reason", "again"]) == 0
    with StudyStore.open(folder) as store:
        assert len(store.plan_history()) == 2


def test_an_edited_plan_file_is_refused_and_a_lost_one_restored(tmp_path, capsys) -> None:
    folder = tmp_path / "study"
    make_study(folder, 2)
    (folder / PLAN_FILE).write_text(plan_text(alpha="alpha = 0.1"))
    line = one_line_error(capsys, ["analyze", str(folder)])
    assert "is not the plan recorded in the study database" in line and "--replace-plan" in line
    assert not (folder / "report.md").exists()
    (folder / PLAN_FILE).unlink()
    assert main(["analyze", str(folder)]) == 0
    assert (folder / PLAN_FILE).read_text() == DEFAULT_TEXT


def test_a_folder_made_before_plans_gets_the_default_plan_and_says_so(tmp_path) -> None:
    folder = tmp_path / "old"
    make_study(folder, 3)
    conn = sqlite3.connect(folder / "study.sqlite")
    conn.execute("DROP TABLE analysis_plan")
    conn.commit()
    conn.close()
    (folder / PLAN_FILE).unlink()
    analyze_folder(folder, tmp_path / "report")
    assert not (folder / PLAN_FILE).exists()  # nothing was fixed, so nothing is written into the folder
    stats = json.loads((tmp_path / "report" / "stats.json").read_text())
    assert stats["plan"]["source"] == "default" and stats["plan"]["fixed_before_data"] is False
    assert stats["plan"]["sha256"] == default_plan().sha256
    report = (tmp_path / "report" / "report.md").read_text()
    assert "**Not fixed before the data.** This folder was made before analysis plans existed" in report


# --------------------------------------------------------------------------- the analysis it declares


def _frame(n: int = 8, seed: int = 0, same_control_difference: bool = False) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n):
        for c in NAMES:
            lv = factor_levels(c)
            t = 30.0 + rng.normal(0, 3) - 6.0 * (lv["control"] == "S")
            if same_control_difference:  # every subject: exactly 5 s faster with S, nothing else varies
                t = 30.0 - 5.0 * (lv["control"] == "S")
            rows.append({"subject": s, "condition": c, **lv, "completion_time": t,
                         "path_length": 1.0 + rng.normal(0, 0.1) - 0.2 * (lv["control"] == "S"),
                         "collisions": float(rng.poisson(0.5)), "success": 1.0})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("scope", ["metric", "study"])
def test_holm_runs_over_each_declared_family(scope: str) -> None:
    plan = parse_plan(plan_text(effects=f'effects = "{scope}"', posthoc=f'posthoc = "{scope}"'))
    section = planned_section(_frame(), plan, "primary")
    effects = {m: r["tests"] for m, r in section["metrics"].items()}
    raw = {m: [r["p"] for r in rows] for m, rows in effects.items()}
    assert len(raw["completion_time"]) == 7 and len(raw["collisions"]) == 3 and len(raw["success"]) == 1
    if scope == "metric":
        for m, rows in effects.items():
            expected = holm([math.nan if p is None else p for p in raw[m]])
            got = [math.nan if r["p_holm"] is None else r["p_holm"] for r in rows]
            np.testing.assert_allclose(got, expected, rtol=1e-12)
            assert {r["family"] for r in rows} == {f"primary: primary tests of {m}"}
    else:
        every = [p for m in effects for p in raw[m]]
        expected = holm([math.nan if p is None else p for p in every])
        got = [math.nan if r["p_holm"] is None else r["p_holm"] for m in effects for r in effects[m]]
        np.testing.assert_allclose(got, expected, rtol=1e-12)
    ct = effects["completion_time"]
    assert ct[0]["p"] < ct[0]["p_holm"] or ct[0]["p_holm"] == 1.0  # the effects are corrected, not only pairs
    pairs = {m: r["pairs"] for m, r in section["posthoc"].items()}
    flat = [p["p"] for m in pairs for p in pairs[m]]
    if scope == "study":
        np.testing.assert_allclose([math.nan if p["p_holm"] is None else p["p_holm"] for m in pairs
                                    for p in pairs[m]], holm([math.nan if p is None else p for p in flat]))
    else:
        for rows in pairs.values():
            np.testing.assert_allclose([math.nan if p["p_holm"] is None else p["p_holm"] for p in rows],
                                       holm([math.nan if p["p"] is None else p["p"] for p in rows]))
    for rows in (*effects.values(), *pairs.values()):
        for r in rows:
            if r["p_holm"] is not None:
                assert r["significant"] == (r["p_holm"] < plan.alpha)


def test_p_zero_stays_zero_and_counts_as_significant() -> None:
    """Every subject exactly 5 s faster with S: the ART's control effect has F = inf and p = 0.0,
    which must stay 0 through Holm and in the report (``p or 1.0`` made it 1)."""
    section = planned_section(_frame(same_control_difference=True), default_plan(), "primary")
    control = section["metrics"]["completion_time"]["tests"][0]
    assert control["effect"] == "control" and control["p"] == 0.0
    assert control["p_holm"] == 0.0 and control["significant"] is True
    stats = {"plan": {"source": "default", "sha256": "0" * 64, "note": "made before plans"},
             "planned": {"primary": section, "secondary": {**section, "metrics": {}, "posthoc": {}}}}
    lines = render_planned(stats)
    assert "| control (T vs S) | F(1, 7) = inf | < 0.001 | < 0.001 | **yes** |" in lines
    # a post-hoc pair with p = 0 is listed among the significant ones
    pair = {"a": "T", "b": "S", "mean_diff": -5.0, "statistic": math.inf, "p": 0.0, "dz": 3.0}
    posthoc = {"completion_time": {"test": "t", "test_label": "paired t-test", "pairs": [pair], "notes": []}}
    from hsc.study.planned import _families
    _families({"completion_time": posthoc["completion_time"]["pairs"]}, "metric", "post-hoc pairs", 0.05, "primary")
    assert pair["p_holm"] == 0.0 and pair["significant"] is True
    stats["planned"]["primary"] = {**section, "posthoc": posthoc}
    lines = render_planned(stats)
    assert any(line.endswith("completion time [s]: 1 of 1 pairs significant.") for line in lines)
    assert "| T vs S | -5 | inf | < 0.001 | < 0.001 | 3 |" in lines


@pytest.mark.parametrize(("test", "label", "column"), [("wilcoxon", "Wilcoxon signed-rank", "W"),
                                                       ("t", "paired t-test", "t")])
def test_the_report_gives_the_one_declared_post_hoc_test(tmp_path, test: str, label: str, column: str) -> None:
    plan = write_plan(tmp_path / "plan.toml", plan_text(test=f'test = "{test}"'))
    folder = tmp_path / "study"
    make_study(folder, 12, plan=plan)  # 12: Wilcoxon's smallest p (2 / 2^12) survives Holm over 28 pairs
    analyze_folder(folder)
    stats = json.loads((folder / "stats.json").read_text())
    posthoc = stats["planned"]["primary"]["posthoc"]["completion_time"]
    assert posthoc["test"] == test and len(posthoc["pairs"]) == 28
    assert all("p_w_holm" not in p and "p_t_holm" not in p for p in posthoc["pairs"])
    assert "posthoc" not in stats["robust"]["completion_time"]
    report = (folder / "report.md").read_text()
    other = {"wilcoxon": "paired t-test", "t": "Wilcoxon signed-rank"}[test]
    assert f"Post-hoc ({label}; Holm family: primary: post-hoc pairs of completion_time" in report
    assert other not in report.split("## Task success")[0]
    significant = [p for p in posthoc["pairs"] if p["significant"]]
    assert significant  # shared control is 12 s faster in the synthetic model: S-T pairs differ
    assert f"| pair | mean difference (2nd - 1st) | {column} | p | p (Holm) | d_z |" in report


def test_completion_time_and_path_are_reported_both_ways(tmp_path) -> None:
    """A 45 s timeout fails some T trials of the synthetic model (40 s on average): the primary rule
    keeps every subject, the secondary (successful trials only) fewer, both in the one report."""
    folder = tmp_path / "study"
    make_study(folder, 8, timeout=45.0)
    analyze_folder(folder)
    stats = json.loads((folder / "stats.json").read_text())
    primary, secondary = stats["planned"]["primary"], stats["planned"]["secondary"]
    assert (primary["rule"], secondary["rule"]) == ("duration", "exclude")
    assert set(secondary["metrics"]) == {"completion_time", "path_length"}
    assert primary["metrics"]["completion_time"]["n_subjects"] == 8
    assert secondary["metrics"]["completion_time"]["n_subjects"] < 8
    assert secondary["metrics"]["path_length"]["n_subjects"] == secondary["metrics"]["completion_time"]["n_subjects"]
    for metric in ("completion_time", "path_length"):
        n_primary = [r["n"] for r in primary["descriptives"][metric]]
        n_secondary = [r["n"] for r in secondary["descriptives"][metric]]
        assert n_primary == [8] * 8 and sum(n_secondary) < 64  # failed trials' paths go too
    report = (folder / "report.md").read_text()
    headline = report.split("## Task success")[0]
    assert "### Primary rule: failed trials counted with the time they lasted (at most the timeout)" in headline
    assert "### Secondary rule: successful trials only" in headline
    assert "| condition | completion time [s], duration | completion time [s], exclude | linear motion [m], " \
           "duration | linear motion [m], exclude |" in headline
    assert "## Three-way repeated-measures ANOVA (secondary: the paper's analysis, for comparison)" in report
    assert "## Beyond the paper's ANOVA (exploratory)" in report


def test_fig5_marks_the_planned_tests_by_their_holm_p() -> None:
    from hsc.study.figures import _significance

    anova = {"completion_time": {"effects": [{"label": "haptics", "p": 0.001, "significant": True}]}}
    planned = {"primary": {"metrics": {"completion_time": {"tests": [
        {"label": "control", "p": 0.0004, "p_holm": 0.0028, "significant": True},
        {"label": "arm B", "p": 0.02, "p_holm": 0.12, "significant": False}]}}}}
    assert _significance({"anova": anova, "planned": planned}, "completion_time") == "control **"
    assert _significance({"anova": anova}, "completion_time") == "haptics **"  # no plan: the ANOVA's, as before
