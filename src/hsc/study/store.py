"""The study folder: one SQLite database (``study.sqlite``) and one Parquet time series per trial
(``trials/<subject>_<condition>.parquet``). Schema and guarantees in docs/study.md.

Crash safety:

* the database runs in WAL mode with ``synchronous=FULL``; every change is one transaction;
* a trial's series is written to ``<name>.part``, flushed, fsync'ed and renamed into place
  *before* the one transaction that stores its metrics and marks it ``done``; a trial is
  therefore either done with its file complete, or not done;
* :meth:`StudyStore.recover` (run before every resume) deletes stray ``*.part`` files and the
  series of trials that are not done, and puts done trials whose file has vanished back to
  pending, so the runner redoes exactly the trials that have no complete record (a done trial's
  file must exist and its Parquet footer read; an unreadable one is deleted and redone);
* a lock file (``study.lock``, ``flock``) keeps two runners out of one folder;
* a new database is built complete (schema and planned trials) in a temporary file of the folder
  and hard-linked to ``study.sqlite`` in one step, so an interrupted creation leaves no half-made
  study (only a temporary file, removed by the next creation), and of two creators racing for
  one folder exactly one makes it: the other opens it (and is then refused by the run lock or by
  a different configuration, with that message). A ``study.sqlite`` without any table (left by
  an interrupted creation of an older hsc) counts as not yet created.

Only the parent process of a run writes here; workers return their results to it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import sqlite3
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from hsc.conditions import ALL_CONDITIONS
from hsc.errors import HscError
from hsc.study.design import LATIN_SQUARE, StudyDesign, TrialSpec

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
    trial_fn TEXT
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
    UNIQUE (subject, condition, practice)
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


class StudyFolderError(HscError):
    """The folder is not a study folder, was made with other settings, or is in use."""


class StudyDatabaseDamaged(StudyFolderError):
    """study.sqlite does not pass SQLite's integrity check or holds values of the wrong type."""


def _damaged(db: object, detail: str) -> StudyDatabaseDamaged:
    return StudyDatabaseDamaged(f"the study database {db} is damaged ({detail}); restore it from a copy "
                                "or start a new study folder")


def now_utc() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class StudyConfig:
    """Everything that decides a simulated study's results; a folder accepts only its own."""

    subjects: int
    seed: int
    seed_scheme: str
    practice: bool
    timeout: float
    params_toml: str
    param_hash: str
    layout: str
    layout_hash: str
    rates_json: str
    trial_fn: str
    package_version: str

    CHECKED = ("subjects", "seed", "seed_scheme", "practice", "timeout", "param_hash", "layout_hash", "rates_json",
               "trial_fn", "package_version")
    LABELS = {"subjects": "number of subjects (--subjects)", "seed": "study seed (--seed)",
              "seed_scheme": "seed scheme (--seed-scheme)",
              "practice": "practice trial (--practice)", "timeout": "trial timeout (--timeout)",
              "param_hash": "system parameters (hash of the parameter TOML)", "layout_hash": "scene layout",
              "rates_json": "loop rates", "trial_fn": "trial function", "package_version": "hsc version"}

    @property
    def design(self) -> StudyDesign:
        return StudyDesign(self.subjects, self.seed, self.practice, self.seed_scheme)


def encode_metric(value: Any) -> tuple[str, float | int | None, str | None]:
    """(type, value, text) of one metric for the ``metrics`` table (NaN is stored as NULL)."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        return "null", None, None
    if isinstance(value, bool):
        return "bool", int(value), None
    if isinstance(value, int):
        if -(2**63) <= value < 2**63:
            return "int", value, None
        return "json", None, json.dumps(value)
    if isinstance(value, float):
        return "float", (None if math.isnan(value) else value), None
    if isinstance(value, str):
        return "str", None, value
    return "json", None, json.dumps(value, default=str)


def decode_metric(kind: str, value: float | int | None, text: str | None, where: str = "a metric") -> Any:
    """The value :func:`encode_metric` stored; a stored value of another type than its ``kind``
    (a damaged or hand-edited database) raises StudyDatabaseDamaged naming ``where``."""
    def wrong() -> StudyDatabaseDamaged:
        shown = repr(value if text is None else text)
        return _damaged(DB_FILE, f"{where} of type {kind} holds {shown[:40]}")

    if kind == "bool":
        if value not in (0, 1) or isinstance(value, float | str | bytes):
            raise wrong()
        return bool(value)
    if kind == "int":
        if value is not None and not isinstance(value, int):
            raise wrong()
        return value
    if kind == "float":
        if value is not None and not isinstance(value, int | float):
            raise wrong()
        return math.nan if value is None else float(value)
    if kind == "str":
        if not isinstance(text, str):
            raise wrong()
        return text
    if kind == "json":
        try:
            return json.loads(text) if text is not None else None
        except (TypeError, ValueError):
            raise wrong() from None
    return None


def fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system lets a directory be opened
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _series_reads(path: Path) -> bool:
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


def _has_no_tables(db: Path) -> bool:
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
        return False  # unreadable: open() says why


class StudyStore:
    """Access to one study folder. Open with :meth:`create_simulated`, :meth:`create_imported`
    or :meth:`open`; use as a context manager (closes the connection)."""

    def __init__(self, folder: Path, conn: sqlite3.Connection) -> None:
        self.folder = folder
        self.trials_dir = folder / TRIALS_DIR
        self.conn = conn
        self._lock_fd: int | None = None

    # ----------------------------------------------------------------- opening

    @staticmethod
    def _connect(path: Path, readonly: bool = False) -> sqlite3.Connection:
        if readonly:
            conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, isolation_level=None, timeout=30.0)
        else:
            conn = sqlite3.connect(path, isolation_level=None, timeout=30.0)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
        conn.execute("PRAGMA foreign_keys=ON")
        conn.row_factory = sqlite3.Row
        return conn

    @classmethod
    def open(cls, folder: str | Path, readonly: bool = False) -> StudyStore:
        folder = Path(folder)
        db = folder / DB_FILE
        if not db.is_file():
            raise StudyFolderError(f"{folder} is not a study folder (no {DB_FILE}); make one with `hsc study` "
                                   "or `hsc study import`")
        try:
            conn = cls._connect(db, readonly)
        except sqlite3.DatabaseError as exc:
            raise StudyFolderError(f"{db} is not a readable study database: {exc}") from None
        try:
            row = conn.execute("SELECT schema_version FROM study WHERE id = 1").fetchone()
            # every page, not only the first: damage in a late page would otherwise surface as a
            # raw sqlite3 error in the middle of an analysis (milliseconds for a study's few MB)
            check = [r[0] for r in conn.execute("PRAGMA quick_check(3)")]
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise _damaged(db, " ".join(str(exc).split())) from None
        if check != ["ok"]:
            conn.close()
            raise _damaged(db, " ".join(" ".join(str(c) for c in check).split()))
        if row is None or row[0] != SCHEMA_VERSION:
            conn.close()
            raise StudyFolderError(f"{db} has schema version {row[0] if row else None}, this hsc reads "
                                   f"{SCHEMA_VERSION}")
        return cls(folder, conn)

    @classmethod
    def _create(cls, folder: Path, fill: Any) -> StudyStore:
        """Build the database with ``fill(store)`` (in one transaction) in a temporary file, then
        link it into place (module docstring); returns the store opened on the final file."""
        db = folder / DB_FILE
        if folder.exists() and not folder.is_dir():
            raise StudyFolderError(f"{folder} exists and is not a folder")
        if db.is_file() and _has_no_tables(db):
            for suffix in ("", "-wal", "-shm"):
                Path(f"{db}{suffix}").unlink(missing_ok=True)
        if folder.is_dir() and not db.exists() and any(
                # another creator's files are no foreign content: its temporary database, and the
                # database and side files it may link and open between our two checks
                p.name not in (TRIALS_DIR, LOCK_FILE) and not p.name.startswith((f".{DB_FILE}.", DB_FILE))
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
                builder = cls(folder, conn)
                with builder.transaction():
                    fill(builder)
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
                pass  # that creator's database stands (its recovery may have removed our file): opened below
            finally:
                tmp.unlink(missing_ok=True)
            fsync_dir(folder)
        except OSError as exc:
            raise StudyFolderError(f"cannot create the study folder {folder}: {exc.strerror or exc}") from exc
        return cls.open(folder)

    @classmethod
    def create_simulated(cls, folder: str | Path, config: StudyConfig) -> StudyStore:
        """Open the folder of a simulated study, creating it (with all trials pending) if new.
        An existing folder must have been made with the same ``config``."""
        folder = Path(folder)
        db = folder / DB_FILE
        store = cls.open(folder) if db.is_file() and not _has_no_tables(db) else cls._create(
            folder, lambda new: cls._fill_simulated(new, config))
        try:
            store.check_config(config)
        except BaseException:
            store.close()
            raise
        return store

    @staticmethod
    def _fill_simulated(store: StudyStore, config: StudyConfig) -> None:
        """Schema, study row, subjects and the planned trials of a new simulated study."""
        store._create_schema()
        store.conn.execute(
            "INSERT INTO study (id, schema_version, kind, created, package_version, study_seed, seed_scheme, "
            "subjects, practice, timeout, params_toml, param_hash, layout, layout_hash, rates_json, trial_fn) "
            "VALUES (1, ?, 'simulated', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (SCHEMA_VERSION, now_utc(), config.package_version, config.seed, config.seed_scheme, config.subjects,
             int(config.practice), config.timeout, config.params_toml, config.param_hash, config.layout,
             config.layout_hash, config.rates_json, config.trial_fn))
        design = config.design
        for subject in range(design.subjects):
            store.conn.execute("INSERT INTO subjects (subject, label, latin_row, source) VALUES (?, ?, ?, ?)",
                               (subject, f"S{subject:03d}", subject % len(LATIN_SQUARE), "simulated"))
        store.conn.executemany(
            "INSERT INTO trials (subject, condition, position, practice, seed, status, series_file) "
            "VALUES (?, ?, ?, ?, ?, 'pending', ?)",
            [(t.subject, t.condition, t.position, int(t.practice), t.seed, t.series_name)
             for t in design.trials()])

    @classmethod
    def create_imported(cls, folder: str | Path, package_version: str) -> StudyStore:
        """Open the folder of a study of real participants, creating it if new."""
        folder = Path(folder)
        db = folder / DB_FILE

        def fill(store: StudyStore) -> None:
            store._create_schema()
            store.conn.execute("INSERT INTO study (id, schema_version, kind, created, package_version) "
                               "VALUES (1, ?, 'imported', ?, ?)", (SCHEMA_VERSION, now_utc(), package_version))

        store = cls.open(folder) if db.is_file() and not _has_no_tables(db) else cls._create(folder, fill)
        if store.kind != "imported":
            store.close()
            raise StudyFolderError(f"{folder} holds a simulated study; import real participants into a folder "
                                   "of their own")
        return store

    def _create_schema(self) -> None:
        for statement in SCHEMA.split(";"):
            if statement.strip():
                self.conn.execute(statement)
        self.conn.executemany(
            "INSERT INTO conditions (condition, idx, shared_control, haptics, reactive_b) VALUES (?, ?, ?, ?, ?)",
            [(c.name, i, int(c.shared_control), int(c.haptics), int(c.reactive_b))
             for i, c in enumerate(ALL_CONDITIONS)])

    def close(self) -> None:
        self.unlock()
        self.conn.close()

    def __enter__(self) -> StudyStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE ... COMMIT, rolled back on any error)."""
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    # ----------------------------------------------------------------- identity

    @property
    def info(self) -> dict[str, Any]:
        return dict(self.conn.execute("SELECT * FROM study WHERE id = 1").fetchone())

    @property
    def kind(self) -> str:
        return str(self.info["kind"])

    def stored_config(self) -> StudyConfig:
        info = self.info
        if info["kind"] != "simulated":
            raise StudyFolderError(f"{self.folder} holds imported real-participant data, not a simulated study")
        return StudyConfig(
            subjects=info["subjects"], seed=info["study_seed"], seed_scheme=info["seed_scheme"],
            practice=bool(info["practice"]),
            timeout=info["timeout"], params_toml=info["params_toml"], param_hash=info["param_hash"],
            layout=info["layout"], layout_hash=info["layout_hash"], rates_json=info["rates_json"],
            trial_fn=info["trial_fn"], package_version=info["package_version"])

    def check_config(self, config: StudyConfig) -> None:
        """Refuse (StudyFolderError) when the folder was made with other settings."""
        stored = self.stored_config()
        diffs = []
        for name in StudyConfig.CHECKED:
            have, want = getattr(stored, name), getattr(config, name)
            if have != want:
                if name == "param_hash":
                    have, want = have[:12], want[:12]
                diffs.append(f"  {StudyConfig.LABELS[name]}: folder has {have!r}, this run asks for {want!r}")
        if diffs:
            raise StudyFolderError(
                f"{self.folder} holds a study made with other settings, so it cannot be resumed with these:\n"
                + "\n".join(diffs)
                + "\nre-run with the folder's settings to resume it, or choose another --out for a new study")

    # ----------------------------------------------------------------- locking

    def lock(self) -> None:
        """Take the folder's run lock (StudyFolderError if another process holds it)."""
        import fcntl

        fd = os.open(self.folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            raise StudyFolderError(f"another process is running the study in {self.folder}") from exc
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing releases the flock
            self._lock_fd = None

    # ----------------------------------------------------------------- trials

    def trial_specs(self, where: str = "1", params: Iterable[Any] = ()) -> list[tuple[int, TrialSpec]]:
        rows = self.conn.execute(
            f"SELECT id, subject, condition, position, practice, seed FROM trials WHERE {where} "
            "ORDER BY subject, practice DESC, position", tuple(params)).fetchall()
        return [(r["id"], TrialSpec(r["subject"], r["condition"], r["position"] or 0, bool(r["practice"]),
                                    r["seed"] or 0)) for r in rows]

    def pending(self) -> list[tuple[int, TrialSpec]]:
        """Trials without a done record (pending or failed), in schedule order."""
        return self.trial_specs("status != 'done'")

    def counts(self) -> dict[str, int]:
        counts = {"pending": 0, "done": 0, "failed": 0}
        for row in self.conn.execute("SELECT status, COUNT(*) FROM trials GROUP BY status"):
            counts[row[0]] = row[1]
        counts["total"] = sum(counts.values())
        return counts

    def recover(self) -> dict[str, int]:
        """Make the folder consistent before a (re)start; returns what was cleaned up."""
        removed_parts = removed_orphans = reset = 0
        self.trials_dir.mkdir(exist_ok=True)
        for part in self.trials_dir.glob("*.part"):
            part.unlink(missing_ok=True)
            removed_parts += 1
        for stray in self.folder.glob(f".{DB_FILE}.*{CREATING_SUFFIX}*"):  # interrupted creations
            stray.unlink(missing_ok=True)
        rows = self.conn.execute("SELECT id, status, series_file FROM trials WHERE series_file IS NOT NULL").fetchall()
        lost = []
        for row in rows:
            path = self.trials_dir / row["series_file"]
            if row["status"] != "done" and path.exists():
                path.unlink()
                removed_orphans += 1
            elif row["status"] == "done" and not _series_reads(path):
                path.unlink(missing_ok=True)
                lost.append(row["id"])
        if lost:
            with self.transaction():
                for trial_id in lost:
                    self.conn.execute("DELETE FROM metrics WHERE trial_id = ?", (trial_id,))
                    self.conn.execute("UPDATE trials SET status = 'pending', finished = NULL WHERE id = ?",
                                      (trial_id,))
            reset = len(lost)
        if removed_parts or removed_orphans:
            fsync_dir(self.trials_dir)
        return {"removed_part_files": removed_parts, "removed_unrecorded_series": removed_orphans,
                "reset_missing_series": reset}

    def write_series_bytes(self, name: str, data: bytes) -> Path:
        """Write one trial's Parquet bytes atomically: ``name.part``, fsync, rename, fsync folder."""
        from hsc.trial_io import atomic_write_bytes

        final = self.trials_dir / name
        try:
            atomic_write_bytes(final, data)
        except OSError as exc:  # a full disk, a lost mount: the trial stays pending, a rerun resumes
            raise StudyFolderError(f"cannot write the trial series {final}: {exc.strerror or exc}; the trials "
                                   "stored so far are kept, run the same command again to resume") from None
        fsync_dir(self.trials_dir)
        return final

    def record_done(self, trial_id: int, metrics: Mapping[str, Any], *, started: str, finished: str,
                    wall_time: float, series: bytes | None, series_name: str | None) -> None:
        """Store a finished trial: series file first (atomic), then one transaction with its
        metrics and the ``done`` mark."""
        if series is not None and series_name:
            self.write_series_bytes(series_name, series)
        with self.transaction() as conn:
            conn.execute("DELETE FROM metrics WHERE trial_id = ?", (trial_id,))
            conn.executemany("INSERT INTO metrics (trial_id, name, type, value, text) VALUES (?, ?, ?, ?, ?)",
                             [(trial_id, name, *encode_metric(value)) for name, value in metrics.items()])
            conn.execute("UPDATE trials SET status = 'done', started = ?, finished = ?, wall_time = ?, "
                         "attempts = attempts + 1, error = NULL, series_file = ? WHERE id = ?",
                         (started, finished, wall_time, series_name if series is not None else None, trial_id))

    def record_failed(self, trial_id: int, error: str, *, started: str | None = None,
                      finished: str | None = None) -> None:
        with self.transaction() as conn:
            conn.execute("UPDATE trials SET status = 'failed', started = ?, finished = ?, attempts = attempts + 1, "
                         "error = ? WHERE id = ?", (started, finished, error[-4000:], trial_id))

    # ----------------------------------------------------------------- runs

    def start_run(self, executor: str, workers: int | None) -> int:
        with self.transaction() as conn:
            cur = conn.execute("INSERT INTO runs (started, executor, workers) VALUES (?, ?, ?)",
                               (now_utc(), executor, workers))
        return int(cur.lastrowid or 0)

    def finish_run(self, run_id: int, done: int, failed: int, wall_time: float) -> None:
        with self.transaction() as conn:
            conn.execute("UPDATE runs SET finished = ?, trials_done = ?, trials_failed = ?, wall_time = ? "
                         "WHERE id = ?", (now_utc(), done, failed, wall_time, run_id))

    # ----------------------------------------------------------------- reading

    def trials(self, include_practice: bool = False, done_only: bool = True) -> list[dict[str, Any]]:
        """Trial rows (as dicts) with their metrics under ``"metrics"``."""
        where = []
        if not include_practice:
            where.append("practice = 0")
        if done_only:
            where.append("status = 'done'")
        sql = "SELECT * FROM trials" + (" WHERE " + " AND ".join(where) if where else "") + \
            " ORDER BY subject, practice DESC, position, condition"
        rows = [dict(r) for r in self.conn.execute(sql)]
        metrics: dict[int, dict[str, Any]] = {}
        for m in self.conn.execute("SELECT trial_id, name, type, value, text FROM metrics ORDER BY trial_id, name"):
            metrics.setdefault(m["trial_id"], {})[m["name"]] = decode_metric(
                m["type"], m["value"], m["text"], f"metric {m['name']!r} of trial {m['trial_id']}")
        for row in rows:
            row["metrics"] = metrics.get(row["id"], {})
        return rows

    def ratings(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute("SELECT subject, condition, effectiveness FROM ratings "
                                                   "ORDER BY subject, condition")]

    def subjects(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute("SELECT * FROM subjects ORDER BY subject")]

    def runs(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute("SELECT * FROM runs ORDER BY id")]
