"""Tidy exports of a study folder (``hsc export``): one row per trial, and optionally one per tick.

The trial table has the study's identity (kind, package version, parameter hash), the trial's place
in the design (subject and its label, condition and its three factors, autonomy level ("" when the
study has one, or for a T condition), position in the subject's order, practice, seed), its
bookkeeping (status, attempts, wall time, series file), every metric as a column (metrics.json's
keys, hsc.trial.METRIC_KEYS for simulated trials) and the subject's effectiveness rating when one
was imported. The tick table stacks the trials' time series (hsc.series_schema gives each column's
unit) with the subject and condition in front. Both are written as CSV or Parquet; Parquet keeps the
types and the column units.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from hsc.errors import HscError
from hsc.study.store import StudyStore

FORMATS = ("csv", "parquet")
_TRIAL_COLUMNS = ("subject", "condition", "autonomy", "position", "practice", "seed", "status", "attempts",
                  "wall_time", "series_file", "origin")


def trial_table(folder: str | Path, include_practice: bool = False, done_only: bool = False) -> pd.DataFrame:
    """One row per trial of the study in ``folder`` (module docstring)."""
    with StudyStore.open(folder, readonly=True) as store:
        info = store.info
        conditions = {row["condition"]: dict(row) for row in store.conn.execute("SELECT * FROM conditions")}
        labels = {row["subject"]: row["label"] for row in store.subjects()}
        ratings = {(r["subject"], r["condition"]): r["effectiveness"] for r in store.ratings()}
        rows = []
        for trial in store.trials(include_practice=include_practice, done_only=done_only):
            factors = conditions.get(trial["condition"], {})
            row: dict[str, Any] = {
                "study_kind": info.get("kind"), "package_version": info.get("package_version"),
                "study_param_hash": info.get("param_hash"), "trial_id": trial["id"],
                "subject_label": labels.get(trial["subject"]),
            }
            row.update({key: trial.get(key) for key in _TRIAL_COLUMNS})
            for factor in ("shared_control", "haptics", "reactive_b"):
                row[factor] = bool(factors[factor]) if factor in factors else None
            row["practice"] = bool(row["practice"])
            row["effectiveness"] = ratings.get((trial["subject"], trial["condition"]))
            for name, value in trial["metrics"].items():
                row[name if name not in row else f"metric_{name}"] = value
            rows.append(row)
    return pd.DataFrame(rows)


def tick_table(folder: str | Path, include_practice: bool = False) -> pd.DataFrame:
    """The done trials' time series stacked: one row per tick, subject, condition, trial_id first (and the
    autonomy level after the condition in a study of several levels)."""
    from hsc.trial_io import read_series

    folder = Path(folder)
    frames = []
    with StudyStore.open(folder, readonly=True) as store:
        trials = store.trials(include_practice=include_practice, done_only=True)
        series_dir = store.trials_dir
    levels_vary = any(trial["autonomy"] for trial in trials)
    for trial in trials:
        if not trial.get("series_file"):
            continue
        path = series_dir / trial["series_file"]
        try:
            series = read_series(path)
        except Exception as exc:  # pyarrow raises its own types for a damaged file
            raise HscError(f"series of trial {trial['id']} ({path.name}) does not read: {exc}") from exc
        columns: dict[str, Any] = {}
        for name, values in series.items():
            if getattr(values, "ndim", 1) == 2:
                for k in range(values.shape[1]):
                    columns[f"{name}_{k}"] = values[:, k]
            else:
                columns[name] = values
        frame = pd.DataFrame(columns)
        frame.insert(0, "trial_id", trial["id"])
        if levels_vary:
            frame.insert(0, "autonomy", trial["autonomy"])
        frame.insert(0, "condition", trial["condition"])
        frame.insert(0, "subject", trial["subject"])
        frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def write_table(table: pd.DataFrame, path: Path, fmt: str) -> Path:
    """Write ``table`` as CSV or Parquet via a temporary name (never a half-written file)."""
    if fmt not in FORMATS:
        raise HscError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    if fmt == "csv":
        table.to_csv(tmp, index=False)
    else:
        table.to_parquet(tmp, index=False)
    tmp.replace(path)
    return path


def export_study(folder: str | Path, out: str | Path | None = None, fmt: str = "csv", ticks: bool = False,
                 include_practice: bool = False) -> dict[str, Path]:
    """Write ``trials.<fmt>`` (and ``ticks.<fmt>``) into ``out`` (default ``<folder>/export``)."""
    if fmt not in FORMATS:
        raise HscError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    target = Path(out) if out is not None else Path(folder) / "export"
    if target.exists() and not target.is_dir():
        raise HscError(f"--out {target} is a file, not a folder")
    trials = trial_table(folder, include_practice=include_practice)
    target.mkdir(parents=True, exist_ok=True)
    written = {"trials": write_table(trials, target / f"trials.{fmt}", fmt)}
    if ticks:
        written["ticks"] = write_table(tick_table(folder, include_practice=include_practice),
                                       target / f"ticks.{fmt}", fmt)
    return written
