"""The study store: opening or creating a study folder, what study it holds, and its recovery
(the jobs themselves live in the modules of this package, see its docstring)."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hsc.study.store.creation as creation  # modules, not the package: it imports this one
import hsc.study.store.recovery as recovery
from hsc.study.store.config import StudyConfig
from hsc.study.store.errors import StudyFolderError
from hsc.study.store.folder import connect
from hsc.study.store.plan_records import PlanRecords
from hsc.study.store.records import TrialRecords
from hsc.study.store.schema import DB_FILE

if TYPE_CHECKING:
    from hsc.study.plan import AnalysisPlan


class StudyStore(TrialRecords, PlanRecords):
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
    def create_simulated(cls, folder: str | Path, config: StudyConfig, plan: AnalysisPlan | None = None
                         ) -> StudyStore:
        """Open the folder of a simulated study, creating it (with all trials pending and its analysis
        plan, default: the shipped one) if new. An existing folder must have been made with the same
        ``config``; a ``plan`` other than the folder's is taken only while no trial is done
        (:meth:`adopt_plan`)."""
        folder = Path(folder)
        fixed = plan if plan is not None else _default_plan()
        if not creation.is_created(folder):
            creation.build_database(folder, lambda conn: creation.fill_simulated(conn, config, fixed.text))
        store = cls.open(folder)
        try:
            store.check_config(config)
            store.adopt_plan(plan)
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def create_imported(cls, folder: str | Path, package_version: str, plan: AnalysisPlan | None = None
                        ) -> StudyStore:
        """Open the folder of a study of real participants, creating it (with its analysis plan) if new."""
        folder = Path(folder)
        fixed = plan if plan is not None else _default_plan()
        if not creation.is_created(folder):
            creation.build_database(folder, lambda conn: creation.fill_imported(conn, package_version, fixed.text))
        store = cls.open(folder)
        try:
            if store.kind != "imported":
                raise StudyFolderError(f"{folder} holds a simulated study; import real participants into a folder "
                                       "of their own")
            store.adopt_plan(plan)
        except BaseException:
            store.close()
            raise
        return store

    def adopt_plan(self, plan: AnalysisPlan | None) -> None:
        """At creation or resume: the folder's plan file is (re)written from the database, and a
        ``plan`` given by the caller replaces the folder's only while no trial is done (the change
        is recorded); afterwards it is refused (AnalysisPlanError)."""
        if plan is not None:
            self.replace_plan(plan, "", allow_change=False)
        self.check_plan_file()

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


def _default_plan() -> AnalysisPlan:
    from hsc.study.plan import default_plan

    return default_plan()
