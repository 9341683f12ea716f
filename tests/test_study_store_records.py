"""The jobs of the study store one by one, without running trials: writing and reading trials
(hsc.study.store.records), the clean-up before a resume and the check at every opening
(hsc.study.store.recovery), the atomic creation (hsc.study.store.creation) and the run lock
(hsc.study.store.folder). The whole store under real runs, kills and races:
test_study_runner.py, test_study_store_safety.py."""

from __future__ import annotations

import io
import math
import sqlite3
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hsc.study.runner import study_config
from hsc.study.store import DB_FILE, LOCK_FILE, TRIALS_DIR, StudyFolderError, StudyStore, creation
from hsc.study.store.recovery import series_reads

SYNTHETIC = "hsc.study.synthetic:synthetic_trial"


def _series(n: int = 3) -> bytes:
    sink = io.BytesIO()
    pq.write_table(pa.table({"t": [0.01 * k for k in range(n)]}), sink)
    return sink.getvalue()


@pytest.fixture()
def store(tmp_path: Path):
    with StudyStore.create_simulated(tmp_path / "study", study_config(1, trial_fn=SYNTHETIC, practice=True)) as s:
        yield s


def _done(store: StudyStore, trial_id: int, metrics: dict | None = None, series: bytes | None = None) -> str:
    name = next(r["series_file"] for r in store.trials(True, False) if r["id"] == trial_id)
    store.record_done(trial_id, metrics or {"duration": 1.0}, started="s", finished="f", wall_time=0.5,
                      series=_series() if series is None else series, series_name=name)
    return name


def test_the_plan_is_in_schedule_order_and_all_pending(store: StudyStore) -> None:
    specs = store.pending()
    assert len(specs) == 9 and store.counts() == {"pending": 9, "done": 0, "failed": 0, "total": 9}
    assert specs[0][1].practice and not any(s.practice for _, s in specs[1:])  # the practice trial first
    assert [s.position for _, s in specs] == list(range(9))  # the practice trial is position 0
    assert len({s.condition for _, s in specs[1:]}) == 8
    assert store.trial_specs("condition = ?", ["SHR"])[0][1].condition == "SHR"


def test_a_done_trial_has_its_series_file_and_its_metrics(store: StudyStore) -> None:
    trial_id = store.pending()[1][0]
    metrics = {"lifted": True, "seed": 2**63 - 1, "duration": 4.25, "first_motion": math.nan, "phase": "lift",
               "path": [1, 2]}
    name = _done(store, trial_id, metrics)
    assert (store.trials_dir / name).read_bytes() == _series() and not list(store.trials_dir.glob("*.part"))
    assert trial_id not in [i for i, _ in store.pending()]
    assert store.counts()["done"] == 1 and store.counts()["pending"] == 8
    row = next(r for r in store.trials() if r["id"] == trial_id)
    assert row["status"] == "done" and row["attempts"] == 1 and row["series_file"] == name
    assert row["wall_time"] == 0.5 and row["started"] == "s" and row["finished"] == "f"
    got = row["metrics"]
    assert math.isnan(got.pop("first_motion")) and got == {k: v for k, v in metrics.items() if k != "first_motion"}
    _done(store, trial_id, {"duration": 3.0})  # a redo replaces the metrics, it does not add to them
    row = next(r for r in store.trials() if r["id"] == trial_id)
    assert row["metrics"] == {"duration": 3.0} and row["attempts"] == 2


def test_a_failed_trial_keeps_the_end_of_its_error_and_stays_to_do(store: StudyStore) -> None:
    trial_id = store.pending()[2][0]
    store.record_failed(trial_id, "x" * 5000 + "the last line", started="s")
    row = next(r for r in store.trials(done_only=False) if r["id"] == trial_id)
    assert row["status"] == "failed" and row["attempts"] == 1 and len(row["error"]) == 4000
    assert row["error"].endswith("the last line") and row["started"] == "s" and row["finished"] is None
    assert trial_id in [i for i, _ in store.pending()]  # the next run retries it
    assert store.counts()["failed"] == 1
    assert trial_id not in [r["id"] for r in store.trials()]  # done only


def test_reading_filters_practice_and_status(store: StudyStore) -> None:
    practice_id, first_id = store.pending()[0][0], store.pending()[1][0]
    _done(store, practice_id)
    _done(store, first_id)
    assert [r["id"] for r in store.trials()] == [first_id]
    assert sorted(r["id"] for r in store.trials(include_practice=True)) == sorted([practice_id, first_id])
    assert len(store.trials(include_practice=True, done_only=False)) == 9
    assert len(store.trials(done_only=False)) == 8
    assert [s["label"] for s in store.subjects()] == ["S000"] and store.ratings() == []


def test_runs_are_recorded(store: StudyStore) -> None:
    run = store.start_run("serial", None)
    store.finish_run(run, done=3, failed=1, wall_time=2.5)
    (row,) = store.runs()
    assert row["id"] == run and row["executor"] == "serial" and row["finished"] is not None
    assert (row["trials_done"], row["trials_failed"], row["wall_time"]) == (3, 1, 2.5)


def test_a_series_that_cannot_be_written_leaves_the_trial_pending(store: StudyStore, tmp_path: Path) -> None:
    trial_id = store.pending()[1][0]
    store.trials_dir = tmp_path / "gone" / TRIALS_DIR  # a lost mount
    with pytest.raises(StudyFolderError, match="cannot write the trial series .*run the same command again"):
        _done(store, trial_id)
    assert store.counts()["done"] == 0


def test_a_transaction_is_all_or_nothing(store: StudyStore) -> None:
    with pytest.raises(RuntimeError), store.transaction() as conn:
        conn.execute("UPDATE trials SET status = 'done'")
        raise RuntimeError("interrupted")
    assert store.counts()["done"] == 0


def test_recover_redoes_exactly_the_trials_without_a_complete_record(store: StudyStore) -> None:
    ids = [i for i, _ in store.pending()]
    kept, vanished, unreadable = _done(store, ids[1]), _done(store, ids[2]), _done(store, ids[3])
    (store.trials_dir / vanished).unlink()
    (store.trials_dir / unreadable).write_bytes(_series()[:40])  # truncated by a crash of the disk
    pending_name = next(r["series_file"] for r in store.trials(done_only=False) if r["id"] == ids[4])
    (store.trials_dir / pending_name).write_bytes(_series())  # a series whose transaction never ran
    (store.trials_dir / "x.parquet.part").write_bytes(b"half")
    leftovers = [store.folder / f".{DB_FILE}.99-dead.creating", store.folder / f".{DB_FILE}.99-dead.creating-journal"]
    for leftover in leftovers:
        leftover.write_bytes(b"left by a kill")

    assert store.recover() == {"removed_part_files": 1, "removed_unrecorded_series": 1, "reset_missing_series": 2}
    assert sorted(p.name for p in store.trials_dir.iterdir()) == [kept]
    assert not any(p.exists() for p in leftovers)
    assert [r["id"] for r in store.trials()] == [ids[1]]
    assert {ids[2], ids[3], ids[4]} <= {i for i, _ in store.pending()}
    lost = store.conn.execute("SELECT COUNT(*) FROM metrics WHERE trial_id IN (?, ?)", (ids[2], ids[3])).fetchone()
    assert lost[0] == 0  # their metrics went with their done mark
    assert store.recover() == {"removed_part_files": 0, "removed_unrecorded_series": 0, "reset_missing_series": 0}


def test_series_reads_only_a_complete_parquet_file(tmp_path: Path) -> None:
    path = tmp_path / "a.parquet"
    assert not series_reads(path)
    path.write_bytes(_series())
    assert series_reads(path)
    path.write_bytes(_series()[:-10])
    assert not series_reads(path)
    assert not series_reads(tmp_path)  # a folder is no series


def test_a_database_of_another_schema_version_is_refused(store: StudyStore) -> None:
    store.conn.execute("UPDATE study SET schema_version = 99")
    with pytest.raises(StudyFolderError, match="has schema version 99, this hsc reads 1"):
        StudyStore.open(store.folder)


def test_the_run_lock_keeps_a_second_runner_out(store: StudyStore) -> None:
    store.lock()
    assert (store.folder / LOCK_FILE).read_text().strip().isdigit()  # the holder's pid
    with StudyStore.open(store.folder) as other:
        with pytest.raises(StudyFolderError, match="another process is running the study"):
            other.lock()
        store.unlock()
        other.lock()  # free again once released


def test_what_counts_as_a_created_study(tmp_path: Path) -> None:
    db = tmp_path / DB_FILE
    assert not creation.is_created(tmp_path)
    db.write_bytes(b"")
    assert creation.has_no_tables(db) and not creation.is_created(tmp_path)
    db.unlink()
    sqlite3.connect(db).execute("PRAGMA user_version = 3").connection.close()  # a database, no table
    assert creation.has_no_tables(db)
    conn = sqlite3.connect(db)
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    assert not creation.has_no_tables(db) and creation.is_created(tmp_path)
    db.write_bytes(b"not a database at all, but many bytes long " * 200)
    assert not creation.has_no_tables(db)  # unreadable: opening it says why


def test_creation_refuses_foreign_content_but_not_another_creators_files(tmp_path: Path) -> None:
    config = study_config(1, trial_fn=SYNTHETIC)
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(StudyFolderError, match="exists and is not a folder"):
        StudyStore.create_simulated(tmp_path / "a_file", config)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(StudyFolderError, match="is not empty and is not a study folder"):
        StudyStore.create_simulated(foreign, config)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]  # nothing written
    racing = tmp_path / "racing"
    (racing / TRIALS_DIR).mkdir(parents=True)
    (racing / LOCK_FILE).write_text("123\n")
    (racing / f".{DB_FILE}.7-abc.creating").write_bytes(b"")
    with StudyStore.create_simulated(racing, config) as store:
        assert store.counts()["total"] == 8


def test_an_imported_folder_is_no_simulated_study_and_the_other_way_round(tmp_path: Path) -> None:
    with StudyStore.create_imported(tmp_path / "real", "1.0") as store:
        assert store.kind == "imported" and store.counts()["total"] == 0
        with pytest.raises(StudyFolderError, match="imported real-participant data"):
            store.stored_config()
    with pytest.raises(StudyFolderError, match="imported real-participant data"):
        StudyStore.create_simulated(tmp_path / "real", study_config(1, trial_fn=SYNTHETIC))
    StudyStore.create_simulated(tmp_path / "sim", study_config(1, trial_fn=SYNTHETIC)).close()
    with pytest.raises(StudyFolderError, match="holds a simulated study"):
        StudyStore.create_imported(tmp_path / "sim", "1.0")
