"""Making a new study database in one step.

The database is built complete (schema and, for a simulated study, its planned trials) in a
temporary file of the folder and hard-linked to ``study.sqlite``: an interrupted creation leaves
no half-made study (only a temporary file, removed by the next creation or recovery), and of two
creators racing for one folder exactly one makes it; the other opens the winner's database. A
``study.sqlite`` without any table (left by an interrupted creation of an older hsc) counts as
not yet created.
"""

from __future__ import annotations

import os
import secrets
import sqlite3
from collections.abc import Callable
from pathlib import Path

from hsc.study.design import LATIN_SQUARE
from hsc.study.plan import PLAN_FILE
from hsc.study.store.config import StudyConfig
from hsc.study.store.errors import StudyFolderError
from hsc.study.store.folder import fsync_dir, transaction
from hsc.study.store.plan_records import CREATION_REASON, insert_plan
from hsc.study.store.schema import (
    CREATING_SUFFIX,
    DB_FILE,
    LOCK_FILE,
    SCHEMA_VERSION,
    TRIALS_DIR,
    create_schema,
    now_utc,
)


def has_no_tables(db: Path) -> bool:
    """Whether ``db`` is an empty SQLite file or one without any table (an interrupted creation)."""
    try:
        if db.stat().st_size == 0:
            return True
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30.0)
        try:
            return conn.execute("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'").fetchone()[0] == 0
        finally:
            conn.close()
    except (OSError, sqlite3.DatabaseError):
        return False  # unreadable: opening it says why


def is_created(folder: Path) -> bool:
    """Whether ``folder`` holds a study database that a creation finished."""
    db = folder / DB_FILE
    return db.is_file() and not has_no_tables(db)


def build_database(folder: Path, fill: Callable[[sqlite3.Connection], None]) -> None:
    """Create ``folder``'s study database with ``fill(conn)`` (one transaction) in a temporary
    file and link it into place (module docstring). If another creator linked first, its
    database stands. StudyFolderError for a folder with other content or one that cannot be made."""
    db = folder / DB_FILE
    if folder.exists() and not folder.is_dir():
        raise StudyFolderError(f"{folder} exists and is not a folder")
    if db.is_file() and has_no_tables(db):
        for suffix in ("", "-wal", "-shm"):
            Path(f"{db}{suffix}").unlink(missing_ok=True)
    if folder.is_dir() and not db.exists() and any(
            # another creator's files are no foreign content: its temporary database, and the
            # database, side files and plan file it may link, open and write between our two checks
            p.name not in (TRIALS_DIR, LOCK_FILE, PLAN_FILE)
            and not p.name.startswith((f".{DB_FILE}.", DB_FILE, f".{PLAN_FILE}."))
            for p in folder.iterdir()):
        raise StudyFolderError(f"{folder} exists, is not empty and is not a study folder; choose another --out")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / TRIALS_DIR).mkdir(exist_ok=True)
        tmp = folder / f".{DB_FILE}.{os.getpid()}-{secrets.token_hex(6)}{CREATING_SUFFIX}"
        conn = sqlite3.connect(tmp, isolation_level=None, timeout=30.0)
        try:
            conn.execute("PRAGMA journal_mode=DELETE")  # one self-contained file to link into place
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute("PRAGMA foreign_keys=ON")
            conn.row_factory = sqlite3.Row
            with transaction(conn):
                fill(conn)
            conn.close()
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
        except BaseException:  # Ctrl-C, disk full, ...: no trace (a kill's leftover goes at the next recover)
            conn.close()
            for leftover in (tmp, Path(f"{tmp}-journal")):
                leftover.unlink(missing_ok=True)
            raise
        try:
            os.link(tmp, db)  # atomic, and fails if another creator was first
        except (FileExistsError, FileNotFoundError):
            pass  # that creator's database stands (its recovery may have removed our file): the caller opens it
        finally:
            tmp.unlink(missing_ok=True)
        fsync_dir(folder)
    except OSError as exc:
        raise StudyFolderError(f"cannot create the study folder {folder}: {exc.strerror or exc}") from exc


def fill_simulated(conn: sqlite3.Connection, config: StudyConfig, plan_text: str) -> None:
    """Schema, study row, analysis plan, subjects and the planned trials of a new simulated study."""
    create_schema(conn)
    conn.execute(
        "INSERT INTO study (id, schema_version, kind, created, package_version, study_seed, seed_scheme, "
        "subjects, practice, timeout, params_toml, param_hash, layout, layout_hash, rates_json, trial_fn, "
        "autonomy_levels) VALUES (1, ?, 'simulated', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        (SCHEMA_VERSION, now_utc(), config.package_version, config.seed, config.seed_scheme, config.subjects,
         int(config.practice), config.timeout, config.params_toml, config.param_hash, config.layout,
         config.layout_hash, config.rates_json, config.trial_fn, ",".join(config.autonomy_levels) or None))
    insert_plan(conn, plan_text, CREATION_REASON, 0, None)
    design = config.design
    for subject in range(design.subjects):
        conn.execute("INSERT INTO subjects (subject, label, latin_row, source) VALUES (?, ?, ?, ?)",
                     (subject, f"S{subject:03d}", subject % len(LATIN_SQUARE), "simulated"))
    conn.executemany(
        "INSERT INTO trials (subject, condition, position, practice, seed, status, series_file, autonomy) "
        "VALUES (?, ?, ?, ?, ?, 'pending', ?, ?)",
        [(t.subject, t.condition, t.position, int(t.practice), t.seed, t.series_name, t.autonomy)
         for t in design.trials()])


def fill_imported(conn: sqlite3.Connection, package_version: str, plan_text: str) -> None:
    """Schema, study row and analysis plan of a new study of real participants (the import adds the rest)."""
    create_schema(conn)
    conn.execute("INSERT INTO study (id, schema_version, kind, created, package_version) "
                 "VALUES (1, ?, 'imported', ?, ?)", (SCHEMA_VERSION, now_utc(), package_version))
    insert_plan(conn, plan_text, CREATION_REASON, 0, None)
