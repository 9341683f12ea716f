"""The autonomy level as a factor of the study: the design (S conditions once per level, T once,
levels balanced per subject), the runner and its folder (the level reaches the trial, the folder
records the levels, another set is refused, older folders resume), the analysis against hand
computations, the report, and the command line."""

from __future__ import annotations

import json
import re
import sqlite3
from collections import Counter
from itertools import groupby, pairwise
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from hsc.conditions import Condition
from hsc.errors import InvalidParameter
from hsc.study import StudyFolderError, StudyStore, run_study
from hsc.study.autonomy_stats import NOT_ENOUGH, autonomy_analysis, paper_cells, reference_level
from hsc.study.design import StudyDesign, check_autonomy_levels, condition_order, level_order
from hsc.study.store import DB_FILE
from tests.test_cli_errors import one_line_error

TESTS = Path(__file__).resolve().parent
LEVEL_TRIAL = "autonomy_standin:level_trial"
TWO = ("pointing", "pointing+roll")


@pytest.fixture
def standin(monkeypatch):
    """The test double importable by name (the study folder records it as module:function)."""
    monkeypatch.syspath_prepend(str(TESTS))


# ------------------------------------------------------------------------------------------ the design


@pytest.mark.parametrize("levels", [TWO, ("none", "pointing", "pointing+roll"),
                                    ("none", "pointing", "pointing+roll", "pointing+approach")])
def test_each_s_condition_once_per_level_each_t_condition_once_in_the_williams_order(levels):
    design = StudyDesign(3, seed=2, autonomy_levels=levels)
    assert design.trials_per_subject == 4 * len(levels) + 4
    for subject in range(3):
        own = design.subject_trials(subject)
        assert [t.position for t in own] == list(range(1, len(own) + 1))
        counts = Counter((t.condition, t.autonomy) for t in own)
        for name in condition_order(subject):
            if Condition.parse(name).shared_control:
                assert {lv: counts[(name, lv)] for lv in levels} == dict.fromkeys(levels, 1)
                assert [t.autonomy for t in own if t.condition == name] == list(level_order(subject, levels))
            else:
                assert counts[(name, "")] == 1 and sum(c for (n, _), c in counts.items() if n == name) == 1
        # the conditions keep the subject's Williams-square order, each S condition's levels back to back
        assert [name for name, _ in groupby(t.condition for t in own)] == \
            list(condition_order(subject))
    names = [t.series_name for t in design.trials()]
    assert len(set(names)) == len(names)
    assert f"000_SHR_{levels[0]}.parquet" in names and "000_T.parquet" in names
    assert any(t.label.endswith(f"SH {levels[-1]}") for t in design.trials())


@pytest.mark.parametrize("levels", [TWO, ("none", "pointing", "pointing+roll", "pointing+approach")])
def test_even_level_orders_balance_positions_and_carry_over(levels):
    orders = [level_order(s, levels) for s in range(len(levels))]
    assert orders == [level_order(s + len(levels), levels) for s in range(len(levels))]  # cycles with the subjects
    for position in range(len(levels)):
        assert sorted(o[position] for o in orders) == sorted(levels)
    pairs = Counter(pair for o in orders for pair in pairwise(o))
    assert len(pairs) == len(levels) * (len(levels) - 1) and set(pairs.values()) == {1}
    assert StudyDesign(8, autonomy_levels=levels).balanced and not StudyDesign(9, autonomy_levels=levels).balanced


def test_odd_level_orders_balance_over_twice_the_levels():
    levels = ("none", "pointing", "pointing+roll")
    orders = [level_order(s, levels) for s in range(6)]
    for position in range(3):
        assert Counter(o[position] for o in orders) == dict.fromkeys(levels, 2)
    pairs = Counter(pair for o in orders for pair in pairwise(o))
    assert len(pairs) == 6 and set(pairs.values()) == {2}
    assert StudyDesign(24, autonomy_levels=levels).balanced and not StudyDesign(8, autonomy_levels=levels).balanced


def test_one_level_is_the_papers_design_and_bad_levels_are_refused():
    assert StudyDesign(3, autonomy_levels=("pointing",)).trials() == StudyDesign(3).trials()
    assert StudyDesign(3, practice=True, autonomy_levels=TWO).trials()[0].practice
    with pytest.raises(InvalidParameter, match="unknown autonomy level 'roll'; valid: none, pointing"):
        check_autonomy_levels(("pointing", "roll"))
    with pytest.raises(InvalidParameter, match="listed twice"):
        StudyDesign(2, autonomy_levels=("pointing", "pointing"))


# ------------------------------------------------------------------------------------------ the runner


def test_the_trial_runs_at_its_level_and_the_folder_records_the_levels(tmp_path, standin):
    folder = tmp_path / "levels"
    summary = run_study(folder, 2, trial_fn=LEVEL_TRIAL, executor="serial", progress=False, autonomy=TWO)
    assert summary.complete and summary.total == 2 * 12
    with StudyStore.open(folder) as store:
        assert store.info["autonomy_levels"] == "pointing,pointing+roll"
        trials = store.trials()
    for trial in trials:
        expected = trial["autonomy"] or "pointing"  # a T trial runs at the parameter set's level
        assert trial["metrics"]["autonomy_seen"] == expected, trial["series_file"]
        assert (trial["autonomy"] != "") == trial["condition"].startswith("S")
        assert (folder / "trials" / trial["series_file"]).is_file()
    assert {t["series_file"] for t in trials} >= {"000_SHR_pointing+roll.parquet", "001_TR.parquet"}
    again = run_study(folder, 2, trial_fn=LEVEL_TRIAL, executor="serial", progress=False, autonomy=list(TWO))
    assert again.ran == 0 and again.complete
    for other in (None, "pointing", ("pointing+roll", "pointing"), ("pointing", "none")):
        with pytest.raises(StudyFolderError) as refused:
            run_study(folder, 2, trial_fn=LEVEL_TRIAL, executor="serial", progress=False, autonomy=other)
        message = str(refused.value)
        assert "\n" not in message and "autonomy levels pointing,pointing+roll" in message, message


def test_one_level_goes_into_the_parameters(tmp_path, standin):
    folder = tmp_path / "one"
    run_study(folder, 1, trial_fn=LEVEL_TRIAL, executor="serial", progress=False, autonomy="pointing+roll")
    with StudyStore.open(folder) as store:
        assert store.info["autonomy_levels"] is None
        assert "pointing+roll" in store.info["params_toml"]
        trials = store.trials()
    assert len(trials) == 8 and {t["metrics"]["autonomy_seen"] for t in trials} == {"pointing+roll"}
    assert {t["autonomy"] for t in trials} == {""} and "001" not in "".join(t["series_file"] for t in trials)
    with pytest.raises(StudyFolderError, match="levels pointing[+]roll, this run asks for pointing;"):
        run_study(folder, 1, trial_fn=LEVEL_TRIAL, executor="serial", progress=False)


def _as_older_folder(db: Path) -> None:
    """Rewrite a study database in the schema before the autonomy columns (no autonomy_levels, no trials.autonomy)."""
    con = sqlite3.connect(db)
    columns = [r[1] for r in con.execute("PRAGMA table_info(trials)") if r[1] != "autonomy"]
    schema = con.execute("SELECT sql FROM sqlite_master WHERE name = 'trials'").fetchone()[0]
    old = re.sub(r"\n\s*autonomy TEXT[^\n]*", "", schema).replace("condition, autonomy, practice",
                                                                   "condition, practice")
    assert "autonomy" not in old
    con.executescript(f"""
        PRAGMA foreign_keys=OFF;
        BEGIN;
        {old.replace('CREATE TABLE trials', 'CREATE TABLE trials_old')};
        INSERT INTO trials_old ({', '.join(columns)}) SELECT {', '.join(columns)} FROM trials;
        DROP TABLE trials;
        ALTER TABLE trials_old RENAME TO trials;
        ALTER TABLE study DROP COLUMN autonomy_levels;
        COMMIT;
    """)
    con.close()


def test_an_older_folder_resumes_as_its_one_level(tmp_path, standin):
    folder = tmp_path / "old"
    run_study(folder, 2, trial_fn=LEVEL_TRIAL, executor="serial", progress=False)
    _as_older_folder(folder / DB_FILE)
    con = sqlite3.connect(folder / DB_FILE)
    con.execute("UPDATE trials SET status = 'pending' WHERE id = 3")
    con.commit()
    con.close()
    summary = run_study(folder, 2, trial_fn=LEVEL_TRIAL, executor="serial", progress=False)
    assert summary.ran == 1 and summary.complete
    with pytest.raises(StudyFolderError, match="autonomy levels pointing, this run asks for pointing,none"):
        run_study(folder, 2, trial_fn=LEVEL_TRIAL, executor="serial", progress=False, autonomy=("pointing", "none"))
    from hsc.study import analyze_folder

    written = analyze_folder(folder)
    assert "## Autonomy levels" not in written["report"].read_text()


# ------------------------------------------------------------------------------------------ the statistics

# completion time [s] of four subjects at three levels in SHR (none, pointing, pointing+roll)
TABLE = np.array([[12.0, 10.0, 9.0], [15.0, 11.0, 10.0], [11.0, 9.0, 9.5], [14.0, 12.0, 10.0]])
THREE = ("none", "pointing", "pointing+roll")


def _frame(table: np.ndarray = TABLE) -> pd.DataFrame:
    rows = []
    for subject, values in enumerate(table):
        for level, value in zip(THREE, values, strict=True):
            rows.append({"subject": subject, "condition": "SHR", "autonomy": level, "completion_time": value,
                         "success": 1.0, "collisions": float(subject % 2), "peak_force": 2.0 + value / 10})
        rows.append({"subject": subject, "condition": "THR", "autonomy": "", "completion_time": 30.0 + subject,
                     "success": 1.0, "collisions": 0.0, "peak_force": 1.0})
    return pd.DataFrame(rows)


def test_the_one_way_anova_matches_the_hand_computation():
    result = autonomy_analysis(_frame(), THREE)
    assert result["reference"] == "pointing" and [c["condition"] for c in result["conditions"]] == ["SHR"]
    anova = result["conditions"][0]["tests"]["completion_time"]["anova"]
    # by hand: grand mean 11.0417; level means 13, 10.5, 9.625; subject means 10.33, 12, 9.83, 12
    n, k = TABLE.shape
    grand = sum(sum(row) for row in TABLE) / (n * k)
    ss_levels = n * sum((sum(TABLE[:, j]) / n - grand) ** 2 for j in range(k))
    ss_subjects = k * sum((sum(row) / k - grand) ** 2 for row in TABLE)
    ss_total = sum((v - grand) ** 2 for row in TABLE for v in row)
    f_hand = (ss_levels / (k - 1)) / ((ss_total - ss_levels - ss_subjects) / ((k - 1) * (n - 1)))
    assert f_hand == pytest.approx(17.1553398, rel=1e-6)  # 24.5417 / 2 over 4.2917 / 6
    assert anova["F"] == pytest.approx(f_hand, rel=1e-9)
    assert (anova["df1"], anova["df2"]) == (2.0, 6.0)
    assert anova["p"] == pytest.approx(0.0032975652, rel=1e-6)
    assert anova["eta_p2"] == pytest.approx(24.5416667 / (24.5416667 + 4.2916667), rel=1e-6)
    levels = {row["level"]: row for row in result["conditions"][0]["levels"]}
    assert levels["none"]["completion_time"]["mean"] == pytest.approx(13.0)
    assert levels["pointing+roll"]["completion_time"]["sd"] == pytest.approx(np.std(TABLE[:, 2], ddof=1))
    assert levels["pointing"]["successes"] == 4 and levels["pointing"]["n"] == 4


def test_the_paired_comparisons_against_pointing_with_holm():
    tests = autonomy_analysis(_frame(), THREE)["conditions"][0]["tests"]["completion_time"]
    rows = {row["level"]: row for row in tests["comparisons"]}
    assert set(rows) == {"none", "pointing+roll"} and {r["reference"] for r in rows.values()} == {"pointing"}
    none = rows["none"]  # differences none - pointing: 2, 4, 2, 2; mean 2.5, SD 1, t(3) 0.975 = 3.18245
    assert none["mean_difference"] == pytest.approx(2.5)
    assert (none["ci_low"], none["ci_high"]) == pytest.approx((2.5 - 3.1824463 / 2, 2.5 + 3.1824463 / 2), rel=1e-7)
    assert none["p_t"] == pytest.approx(sps.ttest_rel(TABLE[:, 0], TABLE[:, 1]).pvalue, rel=1e-9)
    assert none["p_wilcoxon"] == pytest.approx(sps.wilcoxon([2.0, 4.0, 2.0, 2.0]).pvalue) == pytest.approx(0.125)
    roll = rows["pointing+roll"]  # differences -1, -1, 0.5, -2
    assert roll["mean_difference"] == pytest.approx(-0.875)
    assert roll["p_t"] == pytest.approx(0.1881204, rel=1e-6) and roll["p_wilcoxon"] == pytest.approx(0.25)
    # Holm over the two comparisons: the smaller p doubled, the larger kept (and never below the first)
    assert none["p_t_holm"] == pytest.approx(2 * none["p_t"]) and roll["p_t_holm"] == pytest.approx(roll["p_t"])
    assert none["p_wilcoxon_holm"] == pytest.approx(0.25) and roll["p_wilcoxon_holm"] == pytest.approx(0.25)
    assert none["significant_t"] is True and roll["significant_t"] is False


def test_a_missing_cell_leaves_its_subject_out_and_too_few_complete_subjects_say_so():
    frame = _frame()
    gone = frame.drop(frame.index[(frame.subject == 1) & (frame.autonomy == "pointing+roll")])
    anova = autonomy_analysis(gone, THREE)["conditions"][0]["tests"]["completion_time"]
    assert anova["excluded_subjects"] == [1] and anova["anova"]["n_subjects"] == 3
    assert "1 subject(s) without every level left out: 1" in anova["anova"]["note"]
    few = frame.loc[(frame.subject < 2) & ~((frame.subject == 1) & (frame.autonomy == "none"))]
    result = autonomy_analysis(few, THREE)["conditions"][0]["tests"]["completion_time"]
    assert result["anova"]["F"] is None and NOT_ENOUGH in result["anova"]["note"]
    assert {r["level"]: r["note"] for r in result["comparisons"]}["none"] == NOT_ENOUGH


def test_the_reference_level_and_the_papers_cells():
    assert reference_level(("none", "pointing+roll", "pointing")) == "pointing"
    assert reference_level(("none", "pointing+roll")) == "none"
    cells = paper_cells(_frame(), THREE)
    assert set(zip(cells.condition, cells.autonomy, strict=True)) == {("SHR", "pointing"), ("THR", "")}
    assert len(cells) == 8
    assert paper_cells(_frame(), ("pointing",)) is not None and len(paper_cells(_frame(), ())) == 16


# ------------------------------------------------------------------------------------------ report, exports, CLI


def test_the_report_exports_and_command_line(tmp_path, standin, capsys):
    from hsc.cli import main

    folder = tmp_path / "cli"
    base = ["study", "--subjects", "4", "--out", str(folder), "--trial-fn", LEVEL_TRIAL, "--no-progress",
            "--executor", "serial"]
    assert main([*base, "--autonomy", "pointing,pointing+roll,none"]) == 0
    out = capsys.readouterr().out
    assert "autonomy pointing, pointing+roll, none (each S condition per level" in out and "64/64 trials done" in out
    line = one_line_error(capsys, [*base, "--autonomy", "pointing,none"])
    assert "holds a study of the autonomy levels pointing,pointing+roll,none, this run asks for pointing,none" in line
    line = one_line_error(capsys, [*base, "--autonomy", "pointing,sideways"])
    assert "unknown autonomy level 'sideways'; valid: none, pointing, pointing+roll" in line
    assert main(["analyze", str(folder)]) == 0
    stats = json.loads((folder / "stats.json").read_text())
    section = stats["autonomy"]
    assert section["levels"] == ["pointing", "pointing+roll", "none"] and section["reference"] == "pointing"
    shr = next(c for c in section["conditions"] if c["condition"] == "SHR")
    means = {row["level"]: row["completion_time"]["mean"] for row in shr["levels"]}
    # the double adds -3 s (roll) and +8 s (none) to every S trial that succeeded
    assert means["none"] > means["pointing"] > means["pointing+roll"]
    assert stats["n_trials"] == 4 * 8  # the paper's sections: the T trials and the S trials at pointing
    assert stats["study"]["autonomy_levels"] == ["pointing", "pointing+roll", "none"]
    report = (folder / "report.md").read_text()
    assert "## Autonomy levels" in report
    assert "pointing+roll - pointing" in report and "none - pointing" in report
    assert "![Completion time per autonomy level](fig_autonomy.png)" in report
    assert (folder / "fig_autonomy.png").stat().st_size > 10_000
    assert main(["export", str(folder)]) == 0
    trials = pd.read_csv(folder / "export" / "trials.csv", keep_default_na=False)
    assert Counter(trials["autonomy"]) == {"": 16, "pointing": 16, "pointing+roll": 16, "none": 16}


def test_trial_and_teleop_take_one_level(tmp_path, capsys, monkeypatch):
    from hsc.cli import main

    for argv in (["trial", "--autonomy", "roll"], ["teleop", "--autonomy", "roll"]):
        line = one_line_error(capsys, argv)
        assert "argument --autonomy: unknown autonomy level 'roll'; valid: none, pointing" in line
    line = one_line_error(capsys, ["trial", "--autonomy", "pointing,none"])
    assert "one autonomy level" in line
    import hsc.trial

    seen = []
    real = hsc.trial.run_trial

    def recording(*args, **kwargs):
        seen.append((kwargs["params"].control.autonomy, kwargs["param_set"]))
        return real(*args, **kwargs)

    monkeypatch.setattr(hsc.trial, "run_trial", recording)
    main(["trial", "--condition", "SHR", "--timeout", "0.2", "--autonomy", "pointing+approach",
          "--out", str(tmp_path / "t")])
    assert seen == [("pointing+approach", "study, control.autonomy = pointing+approach")]
    metrics = json.loads((tmp_path / "t" / "metrics.json").read_text())
    assert metrics["param_set"] == "study, control.autonomy = pointing+approach"


def test_teleop_starts_its_session_at_the_level(monkeypatch, capsys):
    pytest.importorskip("viser")
    import hsc.teleop.session
    from hsc.cli import main

    class Started(Exception):
        pass

    def capture(config, system=None):
        raise Started(config.params.control.autonomy)

    monkeypatch.setattr(hsc.teleop.session, "TeleopSession", capture)
    with pytest.raises(Started, match="pointing[+]roll[+]approach"):
        main(["teleop", "--autonomy", "pointing+roll+approach", "--duration", "1"])
    with pytest.raises(Started, match="^pointing$"):
        main(["teleop", "--duration", "1"])
