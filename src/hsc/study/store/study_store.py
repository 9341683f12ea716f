"""The study store: opening or creating a study folder, what study it holds, and its recovery
(the jobs themselves live in the modules of this package, see its docstring)."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import hsc.study.store.creation as creation  # modules, not the package: it imports this one
import hsc.study.store.recovery as recovery
from hsc.study.store.config import StudyConfig
from hsc.study.store.errors import StudyFolderError
from hsc.study.store.folder import connect
from hsc.study.store.records import TrialRecords
from hsc.study.store.schema import DB_FILE


class StudyStore(TrialRecords):
    """Access to one study folder. Open with :meth:`create_simulated`, :meth:`create_imported`
    or :meth:`open`; use as a context manager (closes the connection)."""

    # ----------------------------------------------------------------- opening

    @classmethod
    def open(cls, folder: str | Path, readonly: bool = False) -> StudyStore:
        """Open an existing study folder (StudyFolderError if it is none, StudyDatabaseDamaged if
        its database fails SQLite's integrity check)."""
        folder = Path(folder)
        db = folder / DB_FILE
        if not db.is_file():
            raise StudyFolderError(f"{folder} is not a study folder (no {DB_FILE}); make one with `hsc study` "
                                   "or `hsc study import`")
        try:
            conn = connect(db, readonly)
        except sqlite3.DatabaseError as exc:
            raise StudyFolderError(f"{db} is not a readable study database: {exc}") from None
        try:
            recovery.check_database(conn, db)
        except BaseException:
            conn.close()
            raise
        return cls(folder, conn)

    @classmethod
    def create_simulated(cls, folder: str | Path, config: StudyConfig) -> StudyStore:
        """Open the folder of a simulated study, creating it (with all trials pending) if new.
        An existing folder must have been made with the same ``config``."""
        folder = Path(folder)
        if not creation.is_created(folder):
            creation.build_database(folder, lambda conn: creation.fill_simulated(conn, config))
        store = cls.open(folder)
        try:
            store.check_config(config)
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def create_imported(cls, folder: str | Path, package_version: str) -> StudyStore:
        """Open the folder of a study of real participants, creating it if new."""
        folder = Path(folder)
        if not creation.is_created(folder):
            creation.build_database(folder, lambda conn: creation.fill_imported(conn, package_version))
        store = cls.open(folder)
        if store.kind != "imported":
            store.close()
            raise StudyFolderError(f"{folder} holds a simulated study; import real participants into a folder "
                                   "of their own")
        return store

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
        return StudyConfig.from_study_row(info)

    def check_config(self, config: StudyConfig) -> None:
        """Refuse (StudyFolderError) when the folder was made with other settings."""
        stored = self.stored_config()
        if stored.levels_text != config.levels_text:
            raise StudyFolderError(f"{self.folder} holds a study of the autonomy levels {stored.levels_text}, this run "
                                   f"asks for {config.levels_text}; re-run with --autonomy {stored.levels_text} or "
                                   "choose another --out")
        diffs = stored.differences(config)
        if diffs:
            raise StudyFolderError(
                f"{self.folder} holds a study made with other settings, so it cannot be resumed with these:\n"
                + "\n".join(diffs)
                + "\nre-run with the folder's settings to resume it, or choose another --out for a new study")

    # ----------------------------------------------------------------- resume

    def recover(self) -> dict[str, int]:
        """Make the folder consistent before a (re)start; returns what was cleaned up
        (:func:`hsc.study.store.recovery.recover`)."""
        return recovery.recover(self)
