"""Study folders that survive an interrupted creation, a creation race, a corrupted series file
and an absurd size (docs/study.md, "Crash safety")."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest

from hsc.errors import InvalidParameter
from hsc.study.runner import run_study, study_config
from hsc.study.store import DB_FILE, TRIALS_DIR, StudyFolderError, StudyStore, creation
from hsc.study.store.schema import create_schema

SYNTHETIC = "hsc.study.synthetic:synthetic_trial"


def test_an_interrupted_creation_leaves_no_half_made_study(tmp_path: Path, monkeypatch) -> None:
    folder = tmp_path / "study"
    config = study_config(2, trial_fn=SYNTHETIC)
    original = creation.fill_simulated

    def interrupted(conn, cfg, plan_text):
        create_schema(conn)
        raise KeyboardInterrupt  # Ctrl-C (or a kill) in the middle of the creation

    monkeypatch.setattr(creation, "fill_simulated", interrupted)
    with pytest.raises(KeyboardInterrupt):
        StudyStore.create_simulated(folder, config)
    assert not (folder / DB_FILE).exists() and not list(folder.glob(".study.sqlite.*"))
    (folder / ".study.sqlite.999-dead.creating").write_bytes(b"left by a kill -9")
    monkeypatch.setattr(creation, "fill_simulated", original)
    with StudyStore.create_simulated(folder, config) as store:  # the rerun creates it
        assert store.counts()["pending"] == 16
        store.recover()  # run before every start: removes what a killed creation left
    assert not list(folder.glob(".study.sqlite.*"))


def test_an_empty_database_counts_as_not_yet_created(tmp_path: Path) -> None:
    """What an interrupted creation of an older version left: study.sqlite with no tables."""
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / TRIALS_DIR).mkdir()
    conn = sqlite3.connect(folder / DB_FILE)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.close()
    summary = run_study(folder, 1, trial_fn=SYNTHETIC, executor="serial", progress=False)
    assert summary.complete and summary.done == 8
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / DB_FILE).write_bytes(b"")
    with StudyStore.create_simulated(tmp_path / "empty", study_config(1, trial_fn=SYNTHETIC)) as store:
        assert store.counts()["total"] == 8


def test_creation_race_has_one_study_and_one_clear_refusal(tmp_path: Path) -> None:
    folder = tmp_path / "study"
    config = study_config(3, trial_fn=SYNTHETIC)
    results: list[object] = []
    barrier = threading.Barrier(4)

    def create() -> None:
        barrier.wait()
        try:
            store = StudyStore.create_simulated(folder, config)
        except Exception as exc:  # noqa: BLE001 - what a loser sees is the point of the test
            results.append(exc)
            return
        try:
            store.lock()
            results.append(store.counts()["total"])
        except StudyFolderError as exc:
            results.append(exc)
        finally:
            store.close()

    threads = [threading.Thread(target=create) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(r == 24 or (isinstance(r, StudyFolderError) and "another process" in str(r)) for r in results), results
    assert any(r == 24 for r in results)
    with StudyStore.open(folder) as store:
        assert store.counts()["total"] == 24  # planned once, not twice
    other = study_config(4, trial_fn=SYNTHETIC)
    with pytest.raises(StudyFolderError, match="number of subjects"):
        StudyStore.create_simulated(folder, other)


def test_resume_redoes_a_done_trial_whose_series_does_not_read(tmp_path: Path) -> None:
    folder = tmp_path / "study"
    assert run_study(folder, 1, trial_fn=SYNTHETIC, executor="serial", progress=False).complete
    files = sorted((folder / TRIALS_DIR).glob("*.parquet"))
    files[0].write_bytes(files[0].read_bytes()[:100])  # truncated: exists, but does not read
    files[1].write_bytes(b"not parquet at all")
    summary = run_study(folder, 1, trial_fn=SYNTHETIC, executor="serial", progress=False)
    assert summary.recovered["reset_missing_series"] == 2 and summary.ran == 2 and summary.complete
    import pyarrow.parquet as pq

    for path in files:
        pq.read_metadata(path)


def test_planned_study_size_is_bounded(tmp_path: Path) -> None:
    with pytest.raises(InvalidParameter, match="at most 100000 trials"):
        run_study(tmp_path / "huge", 10_000_000, trial_fn=SYNTHETIC, executor="serial", progress=False)
    assert not (tmp_path / "huge").exists()
    config = study_config(20_000, trial_fn=SYNTHETIC, max_trials=200_000)  # asked for explicitly
    assert config.subjects == 20_000
