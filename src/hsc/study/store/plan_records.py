"""A study folder's analysis plan (hsc.study.plan): the text and sha256 of every plan the folder
has had, in the table ``analysis_plan`` (the last row is the plan in force), and its copy
``analysis-plan.toml`` in the folder.

The first row is written with the folder (in the creation's transaction, before any trial). A
later row replaces the plan: before any trial is done that is allowed; afterwards only when the
caller asks for it explicitly, with a reason, and the row keeps the old hash, the new one, the
time and how many trials were done. Folders made before plans existed have no table: they are
analysed by the default plan, which the report says was not fixed before the data.
"""

from __future__ import annotations

import os
import secrets
import sqlite3
from pathlib import Path
from typing import Any

from hsc.study.plan import PLAN_FILE, AnalysisPlan, AnalysisPlanError, default_plan, parse_plan, plan_hash
from hsc.study.store.folder import OpenStudyFolder, fsync_dir
from hsc.study.store.schema import PLAN_TABLE, PLAN_TABLE_SQL, has_table, now_utc

CREATION_REASON = "fixed when the folder was created"


def insert_plan(conn: sqlite3.Connection, text: str, reason: str, trials_done: int,
                previous: str | None) -> None:
    """One row of ``analysis_plan`` (the caller's transaction)."""
    conn.execute("INSERT INTO analysis_plan (recorded, sha256, plan_toml, previous_sha256, trials_done, reason) "
                 "VALUES (?, ?, ?, ?, ?, ?)", (now_utc(), plan_hash(text), text, previous, trials_done, reason))


def write_plan_file(folder: Path, text: str) -> Path:
    """``analysis-plan.toml`` in ``folder``, written atomically through a temporary file of this
    writer's own (two processes opening a new folder at once both write the same text)."""
    path = folder / PLAN_FILE
    tmp = folder / f".{PLAN_FILE}.{os.getpid()}-{secrets.token_hex(6)}.part"
    try:
        with open(tmp, "wb") as handle:
            handle.write(text.encode())
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(folder)
    return path


class PlanRecords(OpenStudyFolder):
    """The analysis-plan table of an open study folder."""

    def plan_history(self) -> list[dict[str, Any]]:
        """Every plan the folder has had, oldest first ([] for a folder made before plans existed)."""
        if not has_table(self.conn, PLAN_TABLE):
            return []
        return [dict(r) for r in self.conn.execute(
            "SELECT id, recorded, sha256, plan_toml, previous_sha256, trials_done, reason FROM analysis_plan "
            "ORDER BY id")]

    def folder_plan(self) -> AnalysisPlan | None:
        """The plan in force (None for a folder made before plans existed)."""
        history = self.plan_history()
        if not history:
            return None
        row = history[-1]
        return parse_plan(row["plan_toml"], f"recorded in {self.folder}")

    def done_trials(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM trials WHERE status = 'done'").fetchone()[0])

    def check_plan_file(self, restore: bool = True) -> None:
        """The folder's ``analysis-plan.toml`` must be the recorded plan: a missing file is written
        again from the database (``restore``); an edited one is refused (AnalysisPlanError)."""
        plan = self.folder_plan()
        if plan is None:
            return
        path = self.folder / PLAN_FILE
        if not path.is_file():
            if restore:
                write_plan_file(self.folder, plan.text)
            return
        on_disk = path.read_bytes()
        if plan_hash(on_disk.decode("utf-8", errors="replace")) != plan.sha256:
            raise AnalysisPlanError(
                f"{path} is not the plan recorded in the study database (sha256 {plan.sha256[:12]}); an edited plan "
                "counts as a plan change: restore the file, or change the plan with `hsc analyze DIR --replace-plan "
                "FILE --plan-change-reason TEXT`")

    def replace_plan(self, plan: AnalysisPlan, reason: str, *, allow_change: bool) -> bool:
        """Make ``plan`` the folder's plan; returns whether anything changed. The same plan again
        is no change. Once trials are done a change needs ``allow_change`` and a ``reason``
        (AnalysisPlanError otherwise); every change is a new row and the folder's file follows."""
        reason = " ".join(reason.split())
        with self.transaction() as conn:
            history = self.plan_history()
            # a folder made before plans existed is analysed by the default plan: that is what a change replaces
            current = history[-1]["sha256"] if history else default_plan().sha256
            if current == plan.sha256:
                return False
            done = self.done_trials()
            was = f"the plan recorded in the folder (sha256 {current[:12]})" if history else \
                "the default plan (the folder was made before analysis plans existed)"
            if done and not allow_change:
                raise AnalysisPlanError(
                    f"{self.folder} has {done} done trials and is analysed by {was}; a different plan needs "
                    "`hsc analyze DIR --replace-plan FILE --plan-change-reason TEXT` (recorded in the report)")
            if done and not reason:
                raise AnalysisPlanError("a plan change after trials are done needs a reason "
                                        "(--plan-change-reason TEXT)")
            conn.execute(PLAN_TABLE_SQL)
            insert_plan(conn, plan.text, reason or "replaced before any trial was done", done, current)
        write_plan_file(self.folder, plan.text)
        return True
