"""hsc export: a study folder as one tidy row per trial (and per tick), in CSV and Parquet."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hsc.cli import main
from hsc.study import run_study
from hsc.study.store import StudyStore
from hsc.trial_io import read_series

SYNTHETIC = "hsc.study.synthetic:synthetic_trial"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export") / "study"
    run_study(folder, 2, seed=5, trial_fn=SYNTHETIC, executor="serial", progress=False)
    return folder


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_one_row_per_trial_with_its_metrics_and_factors(study, tmp_path, fmt, capsys):
    assert main(["export", str(study), "--format", fmt, "--out", str(tmp_path / "x")]) == 0
    path = tmp_path / "x" / f"trials.{fmt}"
    assert str(path) in capsys.readouterr().out
    table = pd.read_csv(path) if fmt == "csv" else pd.read_parquet(path)
    with StudyStore.open(study, readonly=True) as store:
        trials = store.trials()
    assert len(table) == len(trials) == 16
    assert set(table["condition"]) == {"SHR", "SH", "SR", "S", "THR", "TH", "TR", "T"}
    for trial in trials:
        row = table[(table["subject"] == trial["subject"]) & (table["condition"] == trial["condition"])]
        assert len(row) == 1
        row = row.iloc[0]
        for name in ("completion_time", "path_length", "collisions", "peak_force"):
            want = trial["metrics"][name]
            got = row[name]
            assert (pd.isna(got) and (want is None or np.isnan(want))) or got == pytest.approx(want, rel=1e-12)
        cond = trial["condition"]
        assert bool(row["shared_control"]) == cond.startswith("S")
        assert bool(row["haptics"]) == ("H" in cond) and bool(row["reactive_b"]) == cond.endswith("R")
        assert row["seed"] == trial["seed"] and row["status"] == "done"


def test_tick_table_stacks_every_series(study, tmp_path):
    assert main(["export", str(study), "--format", "parquet", "--ticks", "--out", str(tmp_path)]) == 0
    ticks = pd.read_parquet(tmp_path / "ticks.parquet")
    with StudyStore.open(study, readonly=True) as store:
        trials = store.trials()
        series = {t["id"]: read_series(store.trials_dir / t["series_file"]) for t in trials}
    assert len(ticks) == sum(len(s["t"]) for s in series.values())
    first = trials[0]
    rows = ticks[ticks["trial_id"] == first["id"]]
    np.testing.assert_array_equal(rows["t"].to_numpy(), series[first["id"]]["t"])
    assert list(ticks.columns[:3]) == ["subject", "condition", "trial_id"]


def test_bad_export_arguments_are_one_line_errors(study, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["export", str(study), "--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hsc: error:") and err.count("\n") == 1
    assert main(["export", str(tmp_path / "no-such-study")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
