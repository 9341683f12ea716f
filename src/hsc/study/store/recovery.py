"""Integrity of a study folder: the database check at every opening, and the clean-up before
every (re)start that makes the runner redo exactly the trials without a complete record.

:func:`recover` deletes stray ``*.part`` files, leftovers of interrupted creations and the series
of trials that are not done, and puts done trials whose file is missing or does not read (its
Parquet footer) back to pending.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from hsc.study.store.errors import StudyFolderError, damaged
from hsc.study.store.folder import OpenStudyFolder, fsync_dir
from hsc.study.store.schema import CREATING_SUFFIX, DB_FILE, SCHEMA_VERSION


def check_database(conn: sqlite3.Connection, db: Path) -> None:
    """Refuse a database that is damaged (StudyDatabaseDamaged) or of another schema version
    (StudyFolderError); the caller closes ``conn`` on refusal."""
    try:
        row = conn.execute("SELECT schema_version FROM study WHERE id = 1").fetchone()
        # every page, not only the first: damage in a late page would otherwise surface as a
        # raw sqlite3 error in the middle of an analysis (milliseconds for a study's few MB)
        check = [r[0] for r in conn.execute("PRAGMA quick_check(3)")]
    except sqlite3.DatabaseError as exc:
        raise damaged(db, " ".join(str(exc).split())) from None
    if check != ["ok"]:
        raise damaged(db, " ".join(" ".join(str(c) for c in check).split()))
    if row is None or row[0] != SCHEMA_VERSION:
        raise StudyFolderError(f"{db} has schema version {row[0] if row else None}, this hsc reads "
                               f"{SCHEMA_VERSION}")


def series_reads(path: Path) -> bool:
    """Whether a trial's Parquet file exists and its footer and schema read (a truncated or
    overwritten file does not)."""
    if not path.is_file():
        return False
    import pyarrow.parquet as pq

    try:
        pq.read_metadata(path)
    except Exception:  # pyarrow raises ArrowInvalid (a ValueError), OSError and others
        return False
    return True


def recover(store: OpenStudyFolder) -> dict[str, int]:
    """Make ``store``'s folder consistent before a (re)start (module docstring); returns what was
    cleaned up."""
    removed_parts = removed_orphans = reset = 0
    store.trials_dir.mkdir(exist_ok=True)
    for part in store.trials_dir.glob("*.part"):
        part.unlink(missing_ok=True)
        removed_parts += 1
    for stray in store.folder.glob(f".{DB_FILE}.*{CREATING_SUFFIX}*"):  # interrupted creations
        stray.unlink(missing_ok=True)
    rows = store.conn.execute("SELECT id, status, series_file FROM trials WHERE series_file IS NOT NULL").fetchall()
    lost = []
    for row in rows:
        path = store.trials_dir / row["series_file"]
        if row["status"] != "done" and path.exists():
            path.unlink()
            removed_orphans += 1
        elif row["status"] == "done" and not series_reads(path):
            path.unlink(missing_ok=True)
            lost.append(row["id"])
    if lost:
        with store.transaction():
            for trial_id in lost:
                store.conn.execute("DELETE FROM metrics WHERE trial_id = ?", (trial_id,))
                store.conn.execute("UPDATE trials SET status = 'pending', finished = NULL WHERE id = ?",
                                   (trial_id,))
        reset = len(lost)
    if removed_parts or removed_orphans:
        fsync_dir(store.trials_dir)
    return {"removed_part_files": removed_parts, "removed_unrecorded_series": removed_orphans,
            "reset_missing_series": reset}
