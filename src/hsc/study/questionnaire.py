"""Questionnaires of real participants (paper sec. IV-C): perceived effectiveness on the bipolar
22-point scale, the preferred condition, and NASA-TLX (docs/study.md, "Questionnaires").

``hsc study questionnaire DIR CSV`` checks a CSV file completely (every problem is reported as
one line ``line N: ...``; one problem rejects the whole file) and stores it in the study folder
as ``questionnaire.csv``; ``hsc analyze`` then reports it as the paper's Fig. 5d and its
preference count. Simulated participants give no ratings: a simulated study folder refuses a
questionnaire, and nothing here invents one.

CSV columns (header first, one line per subject and condition):

- ``subject`` (required): the participant label of the folder's imported trials;
- ``condition`` (required): SHR, SH, SR, S, THR, TH, TR or T;
- ``effectiveness`` (required): the bipolar 22-point scale, a whole number 1..22 (1: not at all
  effective, 22: fully effective);
- ``preferred`` (optional column): 1 on the one condition the subject chose as the most effective,
  0 on the others (exactly one 1 per subject);
- ``tlx_mental``, ``tlx_physical``, ``tlx_temporal``, ``tlx_performance``, ``tlx_effort``,
  ``tlx_frustration`` (optional, all six or none): NASA-TLX subscales 0..100 (performance: 0 =
  perfect, 100 = failure, as on the form); the raw TLX is their mean (Hart 2006).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from hsc.errors import HscError
from hsc.file_input import MAX_TABLE_BYTES, read_text_input
from hsc.study.design import CONDITION_NAMES

QUESTIONNAIRE_FILE = "questionnaire.csv"
TLX_SCALES = ("tlx_mental", "tlx_physical", "tlx_temporal", "tlx_performance", "tlx_effort", "tlx_frustration")
REQUIRED = ("subject", "condition", "effectiveness")
OPTIONAL = ("preferred", *TLX_SCALES)
EFFECTIVENESS_RANGE = (1, 22)
MAX_ERRORS = 50


class QuestionnaireError(HscError):
    """A questionnaire file with problems; ``errors`` lists them, one line each."""

    def __init__(self, path: Path, errors: list[str]) -> None:
        self.errors = errors
        shown = errors[:MAX_ERRORS] + ([f"... and {len(errors) - MAX_ERRORS} more"] if len(errors) > MAX_ERRORS
                                       else [])
        super().__init__(f"{path}: not imported ({len(errors)} problem(s)):\n" + "\n".join(shown))


@dataclass(frozen=True)
class QuestionnaireSummary:
    folder: Path
    rows: int
    subjects: int


def _whole(text: str, lo: int, hi: int, what: str) -> int:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what} must be a whole number {lo}..{hi}, got {text!r}") from None
    if not math.isfinite(value) or value != round(value) or not lo <= value <= hi:
        raise ValueError(f"{what} must be a whole number {lo}..{hi}, got {text!r}")
    return int(value)


def _score(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what} must be a number 0..100, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 100.0):
        raise ValueError(f"{what} must be a number 0..100, got {text!r}")
    return value


def read_questionnaire(path: str | Path) -> pd.DataFrame:
    """Validated questionnaire rows (columns subject, condition, effectiveness[, preferred][, TLX
    scales, tlx_raw]); raises :class:`QuestionnaireError` listing every problem."""
    path = Path(path)
    try:
        text = read_text_input(path, "questionnaire", HscError, MAX_TABLE_BYTES, encoding="utf-8-sig")
    except HscError as exc:
        raise QuestionnaireError(path, [str(exc)]) from None
    lines = list(csv.reader(text.splitlines()))
    if not lines:
        raise QuestionnaireError(path, ["the file is empty (a header line is needed)"])
    header = [h.strip() for h in lines[0]]
    errors: list[str] = []
    missing = [c for c in REQUIRED if c not in header]
    unknown = [c for c in header if c not in REQUIRED + OPTIONAL]
    repeated = sorted({c for c in header if header.count(c) > 1})
    tlx_given = [c for c in TLX_SCALES if c in header]
    if missing:
        errors.append(f"line 1: missing column(s) {', '.join(missing)}")
    if unknown:
        errors.append(f"line 1: unknown column(s) {', '.join(unknown)} (known: {', '.join(REQUIRED + OPTIONAL)})")
    if repeated:
        errors.append(f"line 1: repeated column(s) {', '.join(repeated)}")
    if tlx_given and len(tlx_given) != len(TLX_SCALES):
        errors.append(f"line 1: NASA-TLX needs all six columns or none; missing "
                      f"{', '.join(c for c in TLX_SCALES if c not in header)}")
    if errors:
        raise QuestionnaireError(path, errors)
    rows: list[dict[str, Any]] = []
    seen: dict[tuple[str, str], int] = {}
    for number, fields in enumerate(lines[1:], start=2):
        if not any(f.strip() for f in fields):
            continue
        if len(fields) != len(header):
            errors.append(f"line {number}: {len(fields)} fields, the header has {len(header)}")
            continue
        values = {h: f.strip() for h, f in zip(header, fields, strict=True)}
        problems = []
        row: dict[str, Any] = {"line": number}
        subject = values["subject"]
        if not subject or len(subject) > 64:
            problems.append("subject must be a label of 1..64 characters")
        row["subject"] = subject
        condition = values["condition"].upper()
        if condition not in CONDITION_NAMES:
            problems.append(f"condition must be one of {', '.join(CONDITION_NAMES)}, got {values['condition']!r}")
        row["condition"] = condition
        try:
            row["effectiveness"] = _whole(values["effectiveness"], *EFFECTIVENESS_RANGE, "effectiveness")
        except ValueError as exc:
            problems.append(str(exc))
        if "preferred" in values:
            try:
                row["preferred"] = _whole(values["preferred"], 0, 1, "preferred")
            except ValueError as exc:
                problems.append(str(exc))
        for scale in tlx_given:
            try:
                row[scale] = _score(values[scale], scale)
            except ValueError as exc:
                problems.append(str(exc))
        key = (subject, condition)
        if key in seen and subject and condition in CONDITION_NAMES:
            problems.append(f"subject {subject!r} has condition {condition} already on line {seen[key]}")
        seen.setdefault(key, number)
        if problems:
            errors.append(f"line {number}: " + "; ".join(problems))
        else:
            rows.append(row)
    if not rows and not errors:
        errors.append("no data lines")
    if "preferred" in header and not errors:
        for subject in dict.fromkeys(r["subject"] for r in rows):
            chosen = [r for r in rows if r["subject"] == subject and r["preferred"] == 1]
            if len(chosen) != 1:
                errors.append(f"line {next(r['line'] for r in rows if r['subject'] == subject)}: subject "
                              f"{subject!r} must prefer exactly one condition, has {len(chosen)}")
    if errors:
        raise QuestionnaireError(path, errors)
    frame = pd.DataFrame(rows).drop(columns="line")
    if tlx_given:
        frame["tlx_raw"] = frame[list(TLX_SCALES)].mean(axis=1)
    return frame


def import_questionnaire(folder: str | Path, csv_path: str | Path) -> QuestionnaireSummary:
    """Check ``csv_path`` against the study folder's participants and store it as
    ``questionnaire.csv`` (added to an existing one; a subject and condition may appear once)."""
    from hsc.study.store import StudyStore

    folder, csv_path = Path(folder), Path(csv_path)
    frame = read_questionnaire(csv_path)
    with StudyStore.open(folder, readonly=True) as store:
        if store.kind != "imported":
            raise QuestionnaireError(csv_path, [f"{folder} is a simulated study: simulated participants give no "
                                                "ratings (import real participants' trials first)"])
        labels = {r["label"] for r in store.subjects()}
        rated = {(r["subject"], r["condition"]) for r in store.ratings()}
        ids = {r["label"]: r["subject"] for r in store.subjects()}
    errors = [f"subject {s!r} has no trials in {folder}" for s in sorted(set(frame["subject"]) - labels)]
    errors += [f"subject {s!r} condition {c}: an effectiveness rating was imported with the trials already"
               for s, c in zip(frame["subject"], frame["condition"], strict=True) if (ids.get(s), c) in rated]
    target = folder / QUESTIONNAIRE_FILE
    if target.exists():
        old = pd.read_csv(target, dtype={"subject": str})
        if list(old.columns) != list(frame.columns):
            errors.append(f"the columns differ from those of the stored {QUESTIONNAIRE_FILE}: {', '.join(old.columns)}")
        both = set(zip(old["subject"], old["condition"], strict=True)) & set(
            zip(frame["subject"], frame["condition"], strict=True))
        errors += [f"subject {s!r} condition {c} is already in {QUESTIONNAIRE_FILE}" for s, c in sorted(both)]
        frame = pd.concat([old, frame], ignore_index=True)
    if errors:
        raise QuestionnaireError(csv_path, errors)
    tmp = target.with_name(target.name + ".part")
    frame.to_csv(tmp, index=False)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, target)
    return QuestionnaireSummary(folder, len(frame), int(frame["subject"].nunique()))


def load_questionnaire(folder: str | Path, labels: dict[str, int]) -> pd.DataFrame | None:
    """The stored questionnaire with subject labels mapped to the folder's subject numbers."""
    path = Path(folder) / QUESTIONNAIRE_FILE
    if not path.exists():
        return None
    frame = pd.read_csv(path, dtype={"subject": str})
    frame["subject"] = [labels[s] for s in frame["subject"]]
    return frame


def preference_summary(frame: pd.DataFrame) -> dict[str, Any]:
    """Count of subjects preferring each condition; share preferring a shared-control condition
    with an exact binomial test against the 4 of 8 expected by chance (the paper: 15 of 15 chose
    an S condition; 10 SHR, 3 SH, 2 SR)."""
    chosen = frame.loc[frame["preferred"] == 1, "condition"].tolist()
    counts = {name: chosen.count(name) for name in CONDITION_NAMES}
    shared = sum(v for k, v in counts.items() if k.startswith("S"))
    n = len(chosen)
    p = float(sps.binomtest(shared, n, 0.5).pvalue) if n else None
    return {"n": n, "counts": counts, "shared_control": shared, "binomial_p": p,
            "test": "exact binomial, H0: a shared-control condition is chosen with probability 4/8"}


def questionnaire_descriptives(frame: pd.DataFrame, column: str) -> list[dict[str, Any]]:
    """Mean and 95 % Student-t interval of ``column`` per condition."""
    out = []
    for name in CONDITION_NAMES:
        v = frame.loc[frame["condition"] == name, column].dropna().to_numpy(float)
        n = v.size
        mean = float(v.mean()) if n else math.nan
        half = float(sps.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        out.append({"condition": name, "n": int(n), "mean": None if math.isnan(mean) else mean,
                    "ci_low": None if math.isnan(half) else mean - half,
                    "ci_high": None if math.isnan(half) else mean + half})
    return out


def tlx_present(frame: pd.DataFrame) -> bool:
    return "tlx_raw" in frame and bool(np.isfinite(frame["tlx_raw"]).any())
