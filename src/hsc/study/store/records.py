"""Writing and reading the trials of a study folder: the schedule, each trial's series and
metrics (series file first, then one transaction), the runs, the subjects and ratings."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hsc.study.design import TrialSpec
from hsc.study.store.errors import StudyFolderError
from hsc.study.store.folder import OpenStudyFolder, fsync_dir
from hsc.study.store.metric_codec import decode_metric, encode_metric
from hsc.study.store.schema import has_column, now_utc


class TrialRecords(OpenStudyFolder):
    """The trial, run, subject and rating tables of an open study folder."""

    # ----------------------------------------------------------------- the schedule

    @property
    def _autonomy_column(self) -> str:
        """The trials' level as SQL: the column, or '' in a folder made before it existed."""
        return "autonomy" if has_column(self.conn, "trials", "autonomy") else "'' AS autonomy"

    def trial_specs(self, where: str = "1", params: Iterable[Any] = ()) -> list[tuple[int, TrialSpec]]:
        rows = self.conn.execute(
            f"SELECT id, subject, condition, position, practice, seed, {self._autonomy_column} FROM trials "
            f"WHERE {where} ORDER BY subject, practice DESC, position", tuple(params)).fetchall()
        return [(r["id"], TrialSpec(r["subject"], r["condition"], r["position"] or 0, bool(r["practice"]),
                                    r["seed"] or 0, r["autonomy"])) for r in rows]

    def pending(self) -> list[tuple[int, TrialSpec]]:
        """Trials without a done record (pending or failed), in schedule order."""
        return self.trial_specs("status != 'done'")

    def counts(self) -> dict[str, int]:
        counts = {"pending": 0, "done": 0, "failed": 0}
        for row in self.conn.execute("SELECT status, COUNT(*) FROM trials GROUP BY status"):
            counts[row[0]] = row[1]
        counts["total"] = sum(counts.values())
        return counts

    # ----------------------------------------------------------------- writing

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
        for row in rows:
            row.setdefault("autonomy", "")  # a folder made before the column existed: its one level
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
