"""The autonomy levels of a study compared within each shared-control condition (``hsc study
--autonomy``; design in hsc.study.design, levels in hsc.control.autonomy).

The reference level is the paper's, ``pointing``, when the study has it, else the first listed;
the paper's analysis of the eight conditions (hsc.study.stats) runs on the reference level's S
cells and the T cells (:func:`paper_cells`). Per S condition and level: n, mean and SD of completion
time, collisions and peak force, and the success count. Per S condition and metric:

* a one-way repeated-measures ANOVA over the levels (statsmodels ``AnovaRM``, subjects as the
  repeated unit): F(L - 1, (L - 1)(n - 1)), p and partial eta squared; subjects without a value at
  every level are left out, and with fewer than two complete subjects it reports "not enough
  complete subjects" instead;
* each other level against the reference, paired by subject: the mean difference (level -
  reference) with its 95 % Student-t interval, the paired t test's p and the Wilcoxon signed-rank
  test's p (scipy, zero differences dropped), both Holm-corrected over the comparisons of that S
  condition and metric (with two levels there is one comparison, so Holm changes nothing).

Results are plain, JSON-ready dicts (None for undefined numbers), as in hsc.study.stats.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from hsc.conditions import ALL_CONDITIONS
from hsc.study.stats import ALPHA, METRIC_LABELS, json_number

REFERENCE_LEVEL = "pointing"  # the paper's autonomy level (hsc.control.autonomy.DEFAULT_AUTONOMY)
S_CONDITIONS: tuple[str, ...] = tuple(c.name for c in ALL_CONDITIONS if c.shared_control)
DESCRIBED_METRICS: tuple[str, ...] = ("completion_time", "collisions", "peak_force")
TESTED_METRICS: tuple[str, ...] = ("completion_time", "collisions", "peak_force")
NOT_ENOUGH = "not enough complete subjects"
_REL_TOL = 1e-9


def reference_level(levels: tuple[str, ...] | list[str]) -> str:
    """The level the others are compared with and the paper's analysis uses (module docstring)."""
    return REFERENCE_LEVEL if REFERENCE_LEVEL in levels else levels[0]


def paper_cells(frame: pd.DataFrame, levels: tuple[str, ...] | list[str]) -> pd.DataFrame:
    """The rows of the paper's eight conditions: the T trials and the reference level's S trials
    (the whole frame when the study has one level)."""
    if len(levels) < 2 or frame.empty or "autonomy" not in frame:
        return frame
    keep = frame["autonomy"].isin(["", reference_level(levels)])
    return frame.loc[keep].reset_index(drop=True)


def _values(frame: pd.DataFrame, condition: str, level: str, metric: str) -> np.ndarray:
    if metric not in frame:
        return np.zeros(0)
    rows = frame.loc[(frame["condition"] == condition) & (frame["autonomy"] == level), metric]
    return rows.dropna().to_numpy(dtype=float)


def describe_levels(frame: pd.DataFrame, condition: str, levels: tuple[str, ...]) -> list[dict[str, Any]]:
    """Per level of one S condition: n, success count and mean and SD of each described metric."""
    out = []
    for level in levels:
        cell = frame.loc[(frame["condition"] == condition) & (frame["autonomy"] == level)]
        row: dict[str, Any] = {"level": level, "n": int(len(cell))}
        success = cell["success"].dropna() if "success" in cell else pd.Series(dtype=float)
        row["successes"] = int(success.sum()) if success.size else None
        for metric in DESCRIBED_METRICS:
            values = _values(frame, condition, level, metric)
            row[metric] = {"n": int(values.size), "mean": json_number(values.mean()) if values.size else None,
                           "sd": json_number(values.std(ddof=1)) if values.size > 1 else None}
        out.append(row)
    return out


def level_table(frame: pd.DataFrame, condition: str, levels: tuple[str, ...], metric: str
                ) -> tuple[pd.DataFrame, list[int]]:
    """Subjects x levels table of ``metric`` in one S condition (complete subjects only) and the
    subjects left out for lacking a level."""
    cells = frame.loc[(frame["condition"] == condition) & frame["autonomy"].isin(levels),
                      ["subject", "autonomy", metric]].dropna()
    table = cells.pivot(index="subject", columns="autonomy", values=metric).reindex(columns=list(levels))
    subjects = set(frame.loc[frame["condition"] == condition, "subject"])
    complete = table.dropna()
    return complete, sorted(int(s) for s in subjects - set(complete.index))


def oneway_rm_anova(table: pd.DataFrame) -> dict[str, Any]:
    """One-way repeated-measures ANOVA of a subjects x levels table (every cell filled)."""
    n, k = table.shape
    result: dict[str, Any] = {"n_subjects": int(n), "df1": float(k - 1), "df2": float((k - 1) * (n - 1)),
                              "F": None, "p": None, "eta_p2": None, "significant": None, "note": None}
    if n < 2:
        result["note"] = NOT_ENOUGH
        return result
    y = table.to_numpy(dtype=float)
    # sums of squares by hand: they decide the degenerate cases, in which AnovaRM returns round-off
    grand = y.mean()
    ss_levels = n * float(((y.mean(axis=0) - grand) ** 2).sum())
    ss_error = float(((y - y.mean(axis=1, keepdims=True) - y.mean(axis=0) + grand) ** 2).sum())
    scale = max(float(np.abs(y - grand).max()), 1e-300)
    tol = (_REL_TOL * scale) ** 2 * y.size
    if ss_error <= tol:
        if ss_levels <= tol:
            result["note"] = "no variation between the levels or the subjects' differences; F undefined"
        else:
            result.update(F=math.inf, p=0.0, eta_p2=1.0, significant=True,
                          note="every subject shows exactly the same differences (zero error variance); F infinite")
        return result
    from statsmodels.stats.anova import AnovaRM

    long = table.reset_index().melt(id_vars="subject", var_name="autonomy", value_name="y")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        anova = AnovaRM(long, "y", "subject", within=["autonomy"]).fit().anova_table
    F, p = float(anova.loc["autonomy", "F Value"]), float(anova.loc["autonomy", "Pr > F"])
    df1, df2 = result["df1"], result["df2"]
    result.update(F=F, p=p, eta_p2=F * df1 / (F * df1 + df2), significant=bool(p < ALPHA))
    return result


def holm(p_values: list[float | None]) -> list[float | None]:
    """Holm's step-down adjustment of ``p_values`` (None stays None and is not counted)."""
    from statsmodels.stats.multitest import multipletests

    given = [(i, p) for i, p in enumerate(p_values) if p is not None]
    out: list[float | None] = [None] * len(p_values)
    if given:
        adjusted = multipletests([p for _, p in given], method="holm")[1]
        for (i, _), q in zip(given, adjusted, strict=True):
            out[i] = float(q)
    return out


def paired_comparison(level: np.ndarray, reference: np.ndarray, confidence: float = 0.95) -> dict[str, Any]:
    """``level`` - ``reference`` paired by subject: mean difference, Student-t interval, paired t
    test and Wilcoxon signed-rank p (unadjusted)."""
    d = np.asarray(level, dtype=float) - np.asarray(reference, dtype=float)
    n = int(d.size)
    out: dict[str, Any] = {"n": n, "mean_difference": json_number(d.mean()) if n else None,
                           "ci_low": None, "ci_high": None, "t": None, "p_t": None, "p_wilcoxon": None, "note": None}
    if n < 2:
        out["note"] = NOT_ENOUGH
        return out
    sd = float(d.std(ddof=1))
    mean = float(d.mean())
    if sd <= _REL_TOL * max(1.0, float(np.abs(d).max())):
        out.update(ci_low=mean, ci_high=mean, note="every subject shows the same difference; tests undefined")
        return out
    half = float(sps.t.ppf(0.5 + confidence / 2, n - 1) * sd / math.sqrt(n))
    t = mean / (sd / math.sqrt(n))
    out.update(ci_low=mean - half, ci_high=mean + half, t=t, p_t=float(2 * sps.t.sf(abs(t), n - 1)))
    if np.any(d != 0.0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy warns on small samples; the p value stands
            out["p_wilcoxon"] = json_number(sps.wilcoxon(d).pvalue)
    return out


def compare_levels(frame: pd.DataFrame, condition: str, levels: tuple[str, ...], reference: str,
                   metric: str) -> dict[str, Any]:
    """The ANOVA over the levels and the paired comparisons with the reference of one S condition."""
    table, excluded = level_table(frame, condition, levels, metric)
    result: dict[str, Any] = {"metric": metric, "label": METRIC_LABELS.get(metric, metric),
                              "excluded_subjects": excluded, "anova": oneway_rm_anova(table), "comparisons": []}
    if excluded:
        result["anova"]["note"] = ((result["anova"]["note"] + "; ") if result["anova"]["note"] else "") + \
            f"{len(excluded)} subject(s) without every level left out: {', '.join(map(str, excluded))}"
    comparisons = []
    for level in levels:
        if level == reference:
            continue
        pair = frame.loc[(frame["condition"] == condition) & frame["autonomy"].isin((level, reference)),
                         ["subject", "autonomy", metric]].dropna()
        wide = pair.pivot(index="subject", columns="autonomy", values=metric).reindex(
            columns=[level, reference]).dropna()
        row = {"level": level, "reference": reference,
               **paired_comparison(wide[level].to_numpy(float), wide[reference].to_numpy(float))}
        comparisons.append(row)
    for key in ("p_t", "p_wilcoxon"):
        for row, q in zip(comparisons, holm([row[key] for row in comparisons]), strict=True):
            row[f"{key}_holm"] = q
            row[f"significant_{key[2:]}"] = None if q is None else bool(q < ALPHA)
    result["comparisons"] = comparisons
    return result


def autonomy_analysis(frame: pd.DataFrame, levels: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """The levels compared within every S condition of ``frame`` (one row per subject, condition
    and level, column ``autonomy``; module docstring)."""
    levels = tuple(levels)
    reference = reference_level(levels)
    out: dict[str, Any] = {"levels": list(levels), "reference": reference, "alpha": ALPHA,
                           "metrics": list(TESTED_METRICS), "conditions": []}
    present = set(frame["condition"]) if not frame.empty else set()
    for condition in S_CONDITIONS:
        if condition not in present:
            continue
        out["conditions"].append({
            "condition": condition, "levels": describe_levels(frame, condition, levels),
            "tests": {m: compare_levels(frame, condition, levels, reference, m) for m in TESTED_METRICS if m in frame}})
    return out
