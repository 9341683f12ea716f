"""What a study folder holds: its file names and the SQLite schema of ``study.sqlite``
(tables described in docs/study.md)."""

from __future__ import annotations

import sqlite3
from datetime import UTC, datetime

from hsc.conditions import ALL_CONDITIONS

DB_FILE = "study.sqlite"
LOCK_FILE = "study.lock"
TRIALS_DIR = "trials"
SCHEMA_VERSION = 1
CREATING_SUFFIX = ".creating"  # temporary database of a creation in progress (or interrupted)

SCHEMA = """
CREATE TABLE study (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    schema_version INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('simulated', 'imported')),
    created TEXT NOT NULL,
    package_version TEXT NOT NULL,
    study_seed INTEGER,
    seed_scheme TEXT,
    subjects INTEGER,
    practice INTEGER,
    timeout REAL,
    params_toml TEXT,
    param_hash TEXT,
    layout TEXT,
    layout_hash TEXT,
    rates_json TEXT,
    trial_fn TEXT,
    autonomy_levels TEXT  -- the S conditions' autonomy levels, comma-separated (absent in older folders)
);
CREATE TABLE conditions (
    condition TEXT PRIMARY KEY,
    idx INTEGER NOT NULL UNIQUE,
    shared_control INTEGER NOT NULL,
    haptics INTEGER NOT NULL,
    reactive_b INTEGER NOT NULL
);
CREATE TABLE subjects (
    subject INTEGER PRIMARY KEY,
    label TEXT NOT NULL UNIQUE,
    latin_row INTEGER,
    source TEXT NOT NULL CHECK (source IN ('simulated', 'imported'))
);
CREATE TABLE trials (
    id INTEGER PRIMARY KEY,
    subject INTEGER NOT NULL REFERENCES subjects (subject),
    condition TEXT NOT NULL REFERENCES conditions (condition),
    position INTEGER,
    practice INTEGER NOT NULL CHECK (practice IN (0, 1)),
    seed INTEGER,
    status TEXT NOT NULL CHECK (status IN ('pending', 'done', 'failed')),
    started TEXT,
    finished TEXT,
    wall_time REAL,
    series_file TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    error TEXT,
    origin TEXT NOT NULL DEFAULT 'simulated',
    autonomy TEXT NOT NULL DEFAULT '',  -- '': the study's one level (absent in older folders)
    UNIQUE (subject, condition, autonomy, practice)
);
CREATE TABLE metrics (
    trial_id INTEGER NOT NULL REFERENCES trials (id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    type TEXT NOT NULL CHECK (type IN ('bool', 'int', 'float', 'str', 'null', 'json')),
    value BLOB,  -- no type affinity: an INTEGER stays exact (64-bit seeds), a REAL stays REAL
    text TEXT,
    PRIMARY KEY (trial_id, name)
);
CREATE TABLE ratings (
    subject INTEGER NOT NULL REFERENCES subjects (subject),
    condition TEXT NOT NULL REFERENCES conditions (condition),
    effectiveness REAL NOT NULL,
    PRIMARY KEY (subject, condition)
);
CREATE TABLE runs (
    id INTEGER PRIMARY KEY,
    started TEXT NOT NULL,
    finished TEXT,
    executor TEXT,
    workers INTEGER,
    trials_done INTEGER NOT NULL DEFAULT 0,
    trials_failed INTEGER NOT NULL DEFAULT 0,
    wall_time REAL
);
"""
PLAN_TABLE = "analysis_plan"  # absent in folders made before analysis plans existed
PLAN_TABLE_SQL = """
CREATE TABLE IF NOT EXISTS analysis_plan (
    id INTEGER PRIMARY KEY,
    recorded TEXT NOT NULL,          -- UTC ISO 8601
    sha256 TEXT NOT NULL,            -- of plan_toml
    plan_toml TEXT NOT NULL,         -- the plan's full text (analysis-plan.toml is its copy)
    previous_sha256 TEXT,            -- the plan it replaced (NULL: fixed at creation)
    trials_done INTEGER NOT NULL,    -- trials done when it was recorded
    reason TEXT NOT NULL
);
"""
SCHEMA += PLAN_TABLE_SQL


def has_column(conn: sqlite3.Connection, table: str, column: str) -> bool:
    """Whether ``table`` has ``column`` (folders made before a column was added lack it)."""
    return any(row[1] == column for row in conn.execute(f"PRAGMA table_info({table})"))


def has_table(conn: sqlite3.Connection, table: str) -> bool:
    """Whether the database has ``table`` (folders made before a table was added lack it)."""
    return conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (table,)).fetchone() \
        is not None


def now_utc() -> str:
    """A timestamp as the tables store it (ISO 8601, UTC, milliseconds)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def create_schema(conn: sqlite3.Connection) -> None:
    """The tables of a new study and its fixed rows (the eight conditions), inside the caller's
    transaction."""
    for statement in SCHEMA.split(";"):
        if statement.strip():
            conn.execute(statement)
    conn.executemany(
        "INSERT INTO conditions (condition, idx, shared_control, haptics, reactive_b) VALUES (?, ?, ?, ?, ?)",
        [(c.name, i, int(c.shared_control), int(c.haptics), int(c.reactive_b))
         for i, c in enumerate(ALL_CONDITIONS)])
