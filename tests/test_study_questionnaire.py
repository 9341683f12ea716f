"""Questionnaires of real participants (hsc.study.questionnaire): the CSV schema, one-line errors
for bad rows, storage in an imported study folder and the analysis (effectiveness as Fig. 5d,
preference counts, raw NASA-TLX)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from hsc.cli import main
from hsc.conditions import ALL_CONDITIONS
from hsc.study import analyze_folder, import_csv, run_study
from hsc.study.questionnaire import (
    TLX_SCALES,
    QuestionnaireError,
    import_questionnaire,
    preference_summary,
    read_questionnaire,
)

NAMES = [c.name for c in ALL_CONDITIONS]
HEADER = ["subject", "condition", "effectiveness", "preferred", *TLX_SCALES]


def _write(path: Path, rows: list[list[object]], header: list[str] = HEADER) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def _rows(subjects: tuple[str, ...] = ("P01", "P02", "P03", "P04"), seed: int = 0) -> list[list[object]]:
    rng = np.random.default_rng(seed)
    rows = []
    for k, s in enumerate(subjects):
        best = ["SHR", "SH", "SHR", "T"][k % 4]
        for c in ALL_CONDITIONS:
            eff = int(np.clip(round(10 + 6 * c.shared_control + 2 * c.reactive_b + rng.normal(0, 2)), 1, 22))
            tlx = np.clip(60 - 20 * c.shared_control + rng.normal(0, 8, 6), 0, 100).round(1)
            rows.append([s, c.name, eff, int(c.name == best), *tlx])
    return rows


def _trials_csv(path: Path, subjects: tuple[str, ...]) -> Path:
    header = ["subject", "condition", "success", "completion_time", "collisions", "path_length"]
    rows = [[s, n, 1, 20.0 + i + k, 0, 1.0] for k, s in enumerate(subjects) for i, n in enumerate(NAMES)]
    return _write(path, rows, header)


def test_schema_and_analysis(tmp_path: Path) -> None:
    subjects = ("P01", "P02", "P03", "P04")
    import_csv(tmp_path / "lab", _trials_csv(tmp_path / "trials.csv", subjects))
    q = _write(tmp_path / "q.csv", _rows(subjects))
    frame = read_questionnaire(q)
    assert len(frame) == 32 and frame["tlx_raw"].to_numpy() == pytest.approx(frame[list(TLX_SCALES)].mean(axis=1))
    pref = preference_summary(frame)
    assert pref["counts"]["SHR"] == 2 and pref["counts"]["SH"] == 1 and pref["counts"]["T"] == 1
    assert pref["shared_control"] == 3 and pref["n"] == 4
    summary = import_questionnaire(tmp_path / "lab", q)
    assert summary.rows == 32 and summary.subjects == 4
    written = analyze_folder(tmp_path / "lab")
    report = written["report"].read_text()
    assert "## Questionnaires" in report and "| SHR | 2 | 10 |" in report
    assert "NASA-TLX (raw, 0-100)" in report and "perceived effectiveness" in report
    assert "(d) perceived effectiveness" in written["svg"].read_text()  # Fig. 5d
    import json
    stats = json.loads(written["stats"].read_text())
    eff = {r["condition"]: r for r in stats["descriptives"]["effectiveness"]}
    assert eff["SHR"]["mean"] == pytest.approx(frame.loc[frame["condition"] == "SHR", "effectiveness"].mean())
    assert stats["anova"]["tlx_raw"]["n_subjects"] == 4
    # a second import of the same rows is refused, naming the duplicates
    with pytest.raises(QuestionnaireError, match="already in questionnaire.csv"):
        import_questionnaire(tmp_path / "lab", q)


@pytest.mark.parametrize("row, message", [
    (["P01", "SHR", 23, 1, *[50] * 6], "effectiveness must be a whole number 1..22"),
    (["P01", "SHR", 0, 1, *[50] * 6], "effectiveness must be a whole number 1..22"),
    (["P01", "SHR", 5.5, 1, *[50] * 6], "effectiveness must be a whole number 1..22"),
    (["P01", "SHR", "good", 1, *[50] * 6], "effectiveness must be a whole number 1..22, got 'good'"),
    (["P01", "XYZ", 5, 1, *[50] * 6], "condition must be one of"),
    (["P01", "SHR", 5, 2, *[50] * 6], "preferred must be a whole number 0..1"),
    (["P01", "SHR", 5, 1, 101, *[50] * 5], "tlx_mental must be a number 0..100"),
    (["P01", "SHR", 5, 1, "nan", *[50] * 5], "tlx_mental must be a number 0..100"),
    (["P01", "SHR", 5, 1, *[50] * 5], "fields, the header has"),
    (["", "SHR", 5, 1, *[50] * 6], "subject must be a label"),
])
def test_bad_rows_give_one_line_each(tmp_path: Path, row: list[object], message: str) -> None:
    rows = _rows(("P01",))
    rows[0] = row
    with pytest.raises(QuestionnaireError) as info:
        read_questionnaire(_write(tmp_path / "q.csv", rows))
    lines = info.value.errors
    assert any(line.startswith("line 2: ") and message in line for line in lines), lines
    assert all("\n" not in line for line in lines)


def test_file_level_problems(tmp_path: Path) -> None:
    rows = _rows(("P01",))
    dup = rows + [rows[3]]
    with pytest.raises(QuestionnaireError, match="has condition S already on line 5"):
        read_questionnaire(_write(tmp_path / "a.csv", dup))
    two = [r[:3] + [1] + r[4:] for r in rows]
    with pytest.raises(QuestionnaireError, match="must prefer exactly one condition, has 8"):
        read_questionnaire(_write(tmp_path / "b.csv", two))
    none = [r[:3] + [0] + r[4:] for r in rows]
    with pytest.raises(QuestionnaireError, match="must prefer exactly one condition, has 0"):
        read_questionnaire(_write(tmp_path / "b0.csv", none))
    with pytest.raises(QuestionnaireError, match="NASA-TLX needs all six columns"):
        read_questionnaire(_write(tmp_path / "c.csv", [r[:5] for r in rows], HEADER[:5]))
    with pytest.raises(QuestionnaireError, match="unknown column"):
        read_questionnaire(_write(tmp_path / "d.csv", [r + [1] for r in rows], HEADER + ["mood"]))
    with pytest.raises(QuestionnaireError, match="missing column"):
        read_questionnaire(_write(tmp_path / "e.csv", [r[1:] for r in rows], HEADER[1:]))
    minimal = read_questionnaire(_write(tmp_path / "f.csv", [r[:3] for r in rows], HEADER[:3]))
    assert list(minimal.columns) == ["subject", "condition", "effectiveness"]


def test_folder_checks_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a simulated study refuses ratings: nothing is simulated or stored
    run_study(tmp_path / "sim", 1, executor="serial", trial_fn="hsc.study.synthetic:synthetic_trial", progress=False)
    q = _write(tmp_path / "q.csv", _rows(("P01",)))
    with pytest.raises(QuestionnaireError, match="simulated participants give no ratings"):
        import_questionnaire(tmp_path / "sim", q)
    assert not (tmp_path / "sim" / "questionnaire.csv").exists()
    import_csv(tmp_path / "lab", _trials_csv(tmp_path / "t.csv", ("P02",)))
    with pytest.raises(QuestionnaireError, match="subject 'P01' has no trials"):
        import_questionnaire(tmp_path / "lab", q)
    bad = _rows(("P02",))
    bad[2][2] = 40
    bad[5][4] = -3
    code = main(["study", "questionnaire", str(tmp_path / "lab"), str(_write(tmp_path / "bad.csv", bad))])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "line 4: effectiveness must be a whole number 1..22, got '40'" in err
    assert "line 7: tlx_mental must be a number 0..100, got '-3'" in err
    good = _write(tmp_path / "good.csv", _rows(("P02",)))
    assert main(["study", "questionnaire", str(tmp_path / "lab"), str(good)]) == 0
    assert (tmp_path / "lab" / "questionnaire.csv").exists()
