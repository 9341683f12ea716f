"""The study folder: one SQLite database (``study.sqlite``) and one Parquet time series per trial
(``trials/<subject>_<condition>.parquet``). Schema and guarantees in docs/study.md.

Crash safety:

* the database runs in WAL mode with ``synchronous=FULL``; every change is one transaction
  (:mod:`~hsc.study.store.folder`);
* a trial's series is written to ``<name>.part``, flushed, fsync'ed and renamed into place
  *before* the one transaction that stores its metrics and marks it ``done``; a trial is
  therefore either done with its file complete, or not done (:mod:`~hsc.study.store.records`);
* :meth:`StudyStore.recover` (run before every resume) deletes stray ``*.part`` files and the
  series of trials that are not done, and puts done trials whose file has vanished back to
  pending, so the runner redoes exactly the trials that have no complete record (a done trial's
  file must exist and its Parquet footer read; an unreadable one is deleted and redone;
  :mod:`~hsc.study.store.recovery`);
* a lock file (``study.lock``, ``flock``) keeps two runners out of one folder;
* a new database is built complete in a temporary file and hard-linked into place in one step
  (:mod:`~hsc.study.store.creation`), so an interrupted creation leaves no half-made study, and
  of two creators racing for one folder exactly one makes it: the other opens it (and is then
  refused by the run lock or by a different configuration, with that message).

Modules, each with one job: ``schema`` (file names, tables), ``errors``, ``config`` (the settings
a folder accepts), ``metric_codec`` (a metric as a row), ``folder`` (connection, transactions,
run lock), ``creation`` (the atomic creation), ``records`` (writing and reading trials),
``recovery`` (integrity checks, resume), ``study_store`` (:class:`StudyStore`, which ties them).

Only the parent process of a run writes here; workers return their results to it.
"""

from __future__ import annotations

from hsc.study.store.config import StudyConfig
from hsc.study.store.errors import StudyDatabaseDamaged, StudyFolderError
from hsc.study.store.folder import fsync_dir
from hsc.study.store.metric_codec import decode_metric, encode_metric
from hsc.study.store.schema import CREATING_SUFFIX, DB_FILE, LOCK_FILE, SCHEMA, SCHEMA_VERSION, TRIALS_DIR, now_utc
from hsc.study.store.study_store import StudyStore

__all__ = ["CREATING_SUFFIX", "DB_FILE", "LOCK_FILE", "SCHEMA", "SCHEMA_VERSION", "TRIALS_DIR", "StudyConfig",
           "StudyDatabaseDamaged", "StudyFolderError", "StudyStore", "decode_metric", "encode_metric", "fsync_dir",
           "now_utc"]
