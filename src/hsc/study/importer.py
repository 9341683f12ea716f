"""``hsc study import DIR CSV``: trials of real participants (and their perceived-effectiveness
ratings, paper sec. IV-C) into a study folder, so ``hsc analyze`` treats them like a virtual study.

The file is checked completely before anything is written; any error rejects it whole, with
the line number of every problem, and the import is one transaction. The format is in
docs/study.md.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hsc.conditions import Condition
from hsc.errors import HscError, InvalidParameter
from hsc.file_input import MAX_TABLE_BYTES, read_text_input
from hsc.study.plan import AnalysisPlan, resolve_plan
from hsc.study.store import StudyStore, encode_metric, now_utc

REQUIRED_COLUMNS: tuple[str, ...] = ("subject", "condition", "success", "completion_time", "collisions",
                                     "path_length")
OPTIONAL_COLUMNS: tuple[str, ...] = ("position", "practice", "effectiveness", "min_distance", "peak_force",
                                     "mean_force", "mean_speed_b", "reason")
RATING_RANGE: tuple[float, float] = (1.0, 22.0)
"""Default range of the perceived-effectiveness rating: a 22-point bipolar scale, points 1..22."""
MAX_REPORTED_ERRORS = 50
_TRUE = {"1", "true", "yes", "y", "t"}
_FALSE = {"0", "false", "no", "n", "f"}


class CsvImportError(HscError):
    """The CSV file was rejected; ``errors`` lists every problem as 'line N: ...'."""

    def __init__(self, path: Path, errors: list[str]) -> None:
        self.path, self.errors = path, errors
        shown = errors[:MAX_REPORTED_ERRORS]
        more = f"\n  ... and {len(errors) - len(shown)} more" if len(errors) > len(shown) else ""
        super().__init__(f"{path}: rejected, nothing imported ({len(errors)} problem"
                         f"{'s' if len(errors) != 1 else ''}):\n  " + "\n  ".join(shown) + more)


@dataclass
class ImportSummary:
    folder: Path
    trials: int
    ratings: int
    new_subjects: list[str] = field(default_factory=list)


@dataclass
class _Row:
    line: int
    subject: str
    condition: str
    practice: bool
    position: int | None
    metrics: dict[str, Any]
    effectiveness: float | None


def _parse_bool(text: str) -> bool:
    key = text.strip().lower()
    if key in _TRUE:
        return True
    if key in _FALSE:
        return False
    raise ValueError("expected 1/0, true/false or yes/no")


def _number(text: str, lo: float = 0.0, hi: float = math.inf) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError("expected a number") from None
    if not math.isfinite(value):
        raise ValueError("expected a finite number")
    if not lo <= value <= hi:
        raise ValueError(f"expected a number in [{lo:g}, {hi:g}]")
    return value


def _integer(text: str, lo: int = 0, hi: int | None = None) -> int:
    try:
        value = int(text.strip())
    except ValueError:
        raise ValueError("expected a whole number") from None
    if value < lo or (hi is not None and value > hi):
        raise ValueError(f"expected a whole number in [{lo}, {hi if hi is not None else 'inf'}]")
    return value


def read_rows(path: Path, rating_range: tuple[float, float] = RATING_RANGE) -> list[_Row]:
    """Parse and validate the whole file; raises :class:`CsvImportError` listing every problem."""
    lo_rating, hi_rating = rating_range
    if not lo_rating < hi_rating:
        raise InvalidParameter(f"rating range must be (low, high) with low < high, got {rating_range!r}")
    errors: list[str] = []
    try:
        text = read_text_input(path, "trial table", HscError, MAX_TABLE_BYTES, encoding="utf-8-sig")
    except HscError as exc:
        raise CsvImportError(path, [str(exc)]) from None
    rows: list[_Row] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            raise CsvImportError(path, ["line 1: the file is empty (expected a header line)"])
        columns = [c.strip().lower() for c in header]
        seen: set[str] = set()
        for c in columns:
            if c in seen:
                errors.append(f"line 1: column {c!r} appears twice")
            seen.add(c)
        missing = [c for c in REQUIRED_COLUMNS if c not in columns]
        if missing:
            errors.append(f"line 1: missing required column(s): {', '.join(missing)}")
        unknown = [c for c in columns if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
        if unknown:
            errors.append(f"line 1: unknown column(s): {', '.join(map(repr, unknown))}; valid: "
                          f"{', '.join(REQUIRED_COLUMNS + OPTIONAL_COLUMNS)}")
        if errors:
            raise CsvImportError(path, errors)
        for record in reader:
            line = reader.line_num
            if not record or all(not v.strip() for v in record):
                continue
            if len(record) != len(columns):
                errors.append(f"line {line}: {len(record)} fields, the header has {len(columns)}")
                continue
            row = _validate(line, dict(zip(columns, (v.strip() for v in record), strict=True)),
                            (lo_rating, hi_rating), errors)
            if row is not None:
                rows.append(row)
    except csv.Error as exc:
        errors.append(f"line {reader.line_num}: malformed CSV: {exc}")
    if not rows and not errors:
        errors.append("no data lines after the header")
    _check_duplicates(rows, errors)
    if errors:
        raise CsvImportError(path, errors)
    return rows


def _validate(line: int, values: dict[str, str], rating_range: tuple[float, float],
              errors: list[str]) -> _Row | None:
    problems: list[str] = []

    def field_value(name: str, parse: Callable[[str], Any], required: bool = False) -> Any:
        text = values.get(name, "")
        if text == "":
            if required:
                problems.append(f"line {line}: column {name!r} is empty")
            return None
        try:
            return parse(text)
        except ValueError as exc:
            problems.append(f"line {line}: column {name!r}: {exc}, got {text!r}")
            return None

    subject = values.get("subject", "")
    if not subject:
        problems.append(f"line {line}: column 'subject' is empty")
    elif len(subject) > 64:
        problems.append(f"line {line}: column 'subject': at most 64 characters")
    condition = None
    name = values.get("condition", "")
    try:
        condition = Condition.parse(name).name
    except InvalidParameter:
        problems.append(f"line {line}: column 'condition': unknown condition {name!r}; valid: SHR, SH, SR, S, "
                        "THR, TH, TR, T")
    success = field_value("success", _parse_bool, required=True)
    practice = field_value("practice", _parse_bool) or False
    position = field_value("position", lambda t: _integer(t, 0 if practice else 1, 8))
    completion = field_value("completion_time", _number, required=bool(success))
    collisions = field_value("collisions", _integer, required=True)
    path_length = field_value("path_length", _number, required=True)
    extra = {name: field_value(name, _number) for name in ("min_distance", "peak_force", "mean_force",
                                                            "mean_speed_b")}
    effectiveness = field_value("effectiveness", lambda t: _number(t, *rating_range))
    if practice and effectiveness is not None:
        problems.append(f"line {line}: a practice trial carries no effectiveness rating")
    if problems:
        errors.extend(problems)
        return None
    assert condition is not None
    metrics: dict[str, Any] = {"success": bool(success),
                               "completion_time": completion if completion is not None else math.nan,
                               "collisions": int(collisions), "path_length": float(path_length)}
    metrics.update({k: v for k, v in extra.items() if v is not None})
    if values.get("reason"):
        metrics["reason"] = values["reason"]
    return _Row(line, subject, condition, bool(practice), position, metrics, effectiveness)


def _check_duplicates(rows: list[_Row], errors: list[str]) -> None:
    first: dict[tuple[str, str, bool], int] = {}
    positions: dict[tuple[str, int], int] = {}
    for row in rows:
        key = (row.subject, row.condition, row.practice)
        if key in first:
            errors.append(f"line {row.line}: duplicate of line {first[key]} (subject {row.subject!r}, condition "
                          f"{row.condition}{', practice' if row.practice else ''})")
        else:
            first[key] = row.line
        if row.position is not None and not row.practice:
            pkey = (row.subject, row.position)
            if pkey in positions:
                errors.append(f"line {row.line}: subject {row.subject!r} has position {row.position} already on "
                              f"line {positions[pkey]}")
            else:
                positions[pkey] = row.line


def create_imported_folder(folder: str | Path, plan: AnalysisPlan | str | Path | None = None) -> Path:
    """An (empty) folder for real participants with its analysis plan (default: the shipped one),
    so that the plan is fixed before the first participant's data; an existing folder of imported
    data takes ``plan`` only while it has no trial (hsc.study.plan)."""
    from hsc._version import __version__

    fixed = resolve_plan(plan) if plan is not None else None
    with StudyStore.create_imported(folder, __version__, fixed):
        pass
    return Path(folder)


def import_csv(folder: str | Path, csv_path: str | Path,
               rating_range: tuple[float, float] = RATING_RANGE,
               plan: AnalysisPlan | str | Path | None = None) -> ImportSummary:
    """Validate ``csv_path`` and add its trials and ratings to the study folder ``folder``
    (created if new, with the analysis plan ``plan``, default: the shipped one; an existing folder
    must hold imported data, and a ``plan`` given for it must be its own once it has trials). All or
    nothing."""
    from hsc._version import __version__

    folder, csv_path = Path(folder), Path(csv_path)
    fixed = resolve_plan(plan) if plan is not None else None
    rows = read_rows(csv_path, rating_range)
    with StudyStore.create_imported(folder, __version__, fixed) as store, store.transaction():
        # the checks and the inserts in one write transaction: concurrent imports into one folder run one
        # after the other (BEGIN IMMEDIATE waits), each seeing what the other stored
        conn = store.conn
        labels = {r["label"]: r["subject"] for r in store.subjects()}
        existing = {(r["subject"], r["condition"], bool(r["practice"]))
                    for r in conn.execute("SELECT subject, condition, practice FROM trials")}
        errors = [f"line {row.line}: subject {row.subject!r} already has condition {row.condition}"
                  f"{' (practice)' if row.practice else ''} in {folder}"
                  for row in rows
                  if row.subject in labels and (labels[row.subject], row.condition, row.practice) in existing]
        if errors:
            raise CsvImportError(csv_path, errors)
        new_subjects = []
        stamp = now_utc()
        next_id = max(labels.values(), default=-1) + 1
        for row in rows:
            if row.subject not in labels:
                labels[row.subject] = next_id
                conn.execute("INSERT INTO subjects (subject, label, latin_row, source) VALUES (?, ?, NULL, "
                             "'imported')", (next_id, row.subject))
                new_subjects.append(row.subject)
                next_id += 1
        for row in rows:
            subject = labels[row.subject]
            cur = conn.execute("INSERT INTO trials (subject, condition, position, practice, seed, status, "
                               "finished, origin) VALUES (?, ?, ?, ?, NULL, 'done', ?, ?)",
                               (subject, row.condition, row.position, int(row.practice), stamp,
                                f"csv:{csv_path.name}:{row.line}"))
            trial_id = cur.lastrowid
            conn.executemany("INSERT INTO metrics (trial_id, name, type, value, text) VALUES (?, ?, ?, ?, ?)",
                             [(trial_id, k, *encode_metric(v)) for k, v in row.metrics.items()])
            if row.effectiveness is not None:
                conn.execute("INSERT INTO ratings (subject, condition, effectiveness) VALUES (?, ?, ?)",
                             (subject, row.condition, row.effectiveness))
    return ImportSummary(folder, len(rows), sum(r.effectiveness is not None for r in rows), new_subjects)
