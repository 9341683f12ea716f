"""Statistics of the user study, as in the paper's sec. IV-C and Fig. 5.

* task success per condition; mean +- SD of the eight success rates; a Friedman test across the
  eight conditions on the per-subject success (subjects as blocks), and Cochran's Q, the exact
  counterpart of Friedman's test for 0/1 data;
* mean and 95 % confidence interval (Student t) per condition of every metric (Fig. 5);
* Shapiro-Wilk normality test per condition (cell) of every metric;
* three-way repeated-measures ANOVA (statsmodels ``AnovaRM``) with the within-subject factors
  control (T/S), haptics (off/on) and arm B (still/R) on completion time, linear motion
  (path length), collisions and, when present, perceived effectiveness: for each main effect
  and interaction F(1, N-1), p and partial eta squared eta_p^2 = F df1 / (F df1 + df2)
  (= SS_effect / (SS_effect + SS_error)). Every factor has two levels, so sphericity holds.

Degenerate data (a metric without variation, an effect whose error term is zero, too few
subjects) gives a note in the result instead of a crash or meaningless numbers: every effect
is also computed exactly from its per-subject contrast, which detects the cases in which the
least-squares route of ``AnovaRM`` returns round-off.

All functions take a pandas DataFrame with one row per subject and condition (see
:func:`study_frame`) and return plain, JSON-ready dicts (NaN becomes None).
"""

from __future__ import annotations

import math
import warnings
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from hsc.conditions import ALL_CONDITIONS, Condition
from hsc.study.design import CONDITION_NAMES

ALPHA = 0.05
FACTORS: tuple[str, ...] = ("control", "haptics", "arm_b")
LEVELS: dict[str, tuple[str, str]] = {"control": ("T", "S"), "haptics": ("off", "on"), "arm_b": ("still", "R")}
FACTOR_LABELS = {"control": "control (T vs S)", "haptics": "haptics (off vs on)", "arm_b": "arm B (still vs R)"}
METRIC_LABELS = {"completion_time": "completion time [s]", "path_length": "linear motion [m]",
                 "collisions": "collisions", "effectiveness": "perceived effectiveness",
                 "tlx_raw": "NASA-TLX (raw, 0-100)", "peak_force": "peak force [N]"}
ANOVA_METRICS: tuple[str, ...] = ("completion_time", "path_length", "collisions")
LOWER_IS_BETTER = {"completion_time": True, "path_length": True, "collisions": True, "effectiveness": False,
                   "tlx_raw": True}
EFFECTS: tuple[tuple[str, ...], ...] = tuple(
    combo for k in (1, 2, 3) for combo in combinations(FACTORS, k))
"""Main effects and interactions in the order statsmodels reports them."""
_REL_TOL = 1e-9


def json_number(value: Any) -> float | None:
    """A finite float, +-inf, or None for NaN/None (JSON-friendly)."""
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


def factor_levels(condition: str | Condition) -> dict[str, str]:
    c = condition if isinstance(condition, Condition) else Condition.parse(condition)
    return {"control": "S" if c.shared_control else "T", "haptics": "on" if c.haptics else "off",
            "arm_b": "R" if c.reactive_b else "still"}


FAILED_TIME_POLICIES = ("duration", "exclude")


def study_frame(trials: list[dict[str, Any]], ratings: list[dict[str, Any]] | None = None,
                failed_time: str = "duration", failed_metrics: tuple[str, ...] = ("completion_time",)
                ) -> pd.DataFrame:
    """One row per (subject, condition, autonomy level) of the analysed (non-practice, done) trials:
    factor levels, ``autonomy`` (the trial's level, "" when the study has one; hsc.study.design),
    ``success`` (0/1), every numeric metric, and ``effectiveness`` from the ratings.

    An unsuccessful trial has no completion time of its own. ``failed_time="duration"`` (default)
    uses the time the trial lasted (metric ``duration``) instead, so every subject keeps all
    eight cells (the paper's completion-time ANOVA has df2 = N - 1 = 14 with a 92 % success rate,
    so no subject was left out); ``"exclude"`` leaves it missing, and the ANOVA then drops that
    subject. ``failed_metrics`` other than the completion time (e.g. ``path_length``) are left out
    of an unsuccessful trial under ``"exclude"`` too (successful trials only) and kept under
    ``"duration"`` (the path the trial made while it lasted). Column ``completion_substituted``
    marks the substituted values."""
    if failed_time not in FAILED_TIME_POLICIES:
        raise ValueError(f"failed_time must be one of {FAILED_TIME_POLICIES}, got {failed_time!r}")
    rows = []
    for trial in trials:
        if trial.get("practice"):
            continue
        metrics = trial.get("metrics", {})
        row: dict[str, Any] = {"subject": int(trial["subject"]), "condition": str(trial["condition"]),
                               "autonomy": str(trial.get("autonomy") or "")}
        row.update(factor_levels(row["condition"]))
        for name, value in metrics.items():
            if name in ("subject", "condition", "seed"):
                continue
            if isinstance(value, bool | int | float):
                row[name] = float(value)
        row["completion_substituted"] = 0.0
        if "success" in row and not row["success"]:
            substitute = row.get("duration", math.nan) if failed_time == "duration" else math.nan
            row["completion_time"] = substitute if math.isfinite(substitute) else math.nan
            row["completion_substituted"] = float(math.isfinite(row["completion_time"]))
            if failed_time == "exclude":
                for name in failed_metrics:
                    if name in row:
                        row[name] = math.nan
        rows.append(row)
    columns = ["subject", "condition", *FACTORS]
    frame = pd.DataFrame(rows, columns=None if rows else columns)
    if ratings:
        rated = pd.DataFrame([{"subject": int(r["subject"]), "condition": str(r["condition"]),
                               "effectiveness": float(r["effectiveness"])} for r in ratings])
        if frame.empty:
            frame = rated.assign(**{f: [factor_levels(c)[f] for c in rated["condition"]] for f in FACTORS})
        else:
            frame = frame.merge(rated, on=["subject", "condition"], how="outer")
            for f in FACTORS:
                frame[f] = [factor_levels(c)[f] for c in frame["condition"]]
    if not frame.empty and "autonomy" in frame:
        frame["autonomy"] = frame["autonomy"].fillna("")  # rated cells without a trial
    if not frame.empty and frame.duplicated([c for c in ("subject", "condition", "autonomy") if c in frame]).any():
        raise ValueError("more than one analysed trial for a subject, condition and autonomy level")
    return frame


def ordered_conditions(frame: pd.DataFrame) -> list[str]:
    present = set(frame["condition"]) if not frame.empty else set()
    return [name for name in CONDITION_NAMES if name in present]


# --------------------------------------------------------------------------- success


def success_summary(frame: pd.DataFrame) -> dict[str, Any]:
    """Success count and rate per condition, and mean +- SD of the eight rates (sec. IV-C)."""
    per = []
    for name in ordered_conditions(frame):
        values = frame.loc[frame["condition"] == name, "success"].dropna()
        n = int(values.size)
        per.append({"condition": name, "n": n, "successes": int(values.sum()),
                    "rate": json_number(values.mean()) if n else None})
    rates = np.array([p["rate"] for p in per if p["rate"] is not None], dtype=float)
    overall = frame["success"].dropna() if "success" in frame else pd.Series(dtype=float)
    return {"per_condition": per, "mean_rate": json_number(rates.mean()) if rates.size else None,
            "sd_rate": json_number(rates.std(ddof=1)) if rates.size > 1 else None,
            "overall_rate": json_number(overall.mean()) if overall.size else None}


def _success_matrix(frame: pd.DataFrame) -> tuple[np.ndarray, list[str], list[int]]:
    """subjects x conditions success matrix of the subjects with all eight conditions."""
    if frame.empty or "success" not in frame:
        return np.zeros((0, len(CONDITION_NAMES))), list(CONDITION_NAMES), []
    table = frame.pivot(index="subject", columns="condition", values="success").reindex(columns=CONDITION_NAMES)
    complete = table.dropna()
    excluded = sorted(int(s) for s in set(table.index) - set(complete.index))
    return complete.to_numpy(dtype=float), list(CONDITION_NAMES), excluded


def friedman_success(frame: pd.DataFrame) -> dict[str, Any]:
    """Friedman test of success across the eight conditions, subjects as blocks (sec. IV-C)."""
    data, names, excluded = _success_matrix(frame)
    result: dict[str, Any] = {"test": "Friedman chi-square", "k": len(names), "n": int(data.shape[0]),
                              "df": len(names) - 1, "statistic": None, "p": None, "significant": None,
                              "excluded_subjects": excluded, "note": None}
    if data.shape[0] < 2:
        result["note"] = "fewer than two subjects with all eight conditions; test not run"
    elif np.all(data == data[:, :1]):
        result["note"] = ("no subject's success differs between conditions (every row constant); the Friedman "
                          "statistic is undefined and there is no evidence of a difference")
    else:
        res = sps.friedmanchisquare(*data.T)
        result.update(statistic=json_number(res.statistic), p=json_number(res.pvalue),
                      significant=bool(res.pvalue < ALPHA))
    return result


def cochran_q_success(frame: pd.DataFrame) -> dict[str, Any]:
    """Cochran's Q test of success (0/1) across the eight conditions (subjects as blocks)."""
    from statsmodels.stats.contingency_tables import cochrans_q

    data, names, excluded = _success_matrix(frame)
    result: dict[str, Any] = {"test": "Cochran Q", "k": len(names), "n": int(data.shape[0]), "df": len(names) - 1,
                              "statistic": None, "p": None, "significant": None, "excluded_subjects": excluded,
                              "note": None}
    if data.shape[0] < 2:
        result["note"] = "fewer than two subjects with all eight conditions; test not run"
    elif not np.isin(data, (0.0, 1.0)).all():
        result["note"] = "success is not 0/1 per subject and condition; test not run"
    elif np.all(data == data[:, :1]):
        result["note"] = "no subject's success differs between conditions; Q is undefined"
    else:
        res = cochrans_q(data.astype(int))
        result.update(statistic=json_number(res.statistic), p=json_number(res.pvalue),
                      significant=bool(res.pvalue < ALPHA))
    return result


# --------------------------------------------------------------------------- per cell


def describe(frame: pd.DataFrame, metric: str, confidence: float = 0.95) -> list[dict[str, Any]]:
    """Mean, SD and the Student-t confidence interval of the mean of ``metric`` per condition."""
    out = []
    for name in ordered_conditions(frame):
        values = frame.loc[frame["condition"] == name, metric].dropna().to_numpy(dtype=float) \
            if metric in frame else np.zeros(0)
        n = values.size
        mean = float(values.mean()) if n else math.nan
        sd = float(values.std(ddof=1)) if n > 1 else math.nan
        half = float(sps.t.ppf(0.5 + confidence / 2, n - 1) * sd / math.sqrt(n)) if n > 1 else math.nan
        out.append({"condition": name, "n": int(n), "mean": json_number(mean), "sd": json_number(sd),
                    "ci_low": json_number(mean - half), "ci_high": json_number(mean + half)})
    return out


def shapiro_per_condition(frame: pd.DataFrame, metric: str) -> list[dict[str, Any]]:
    """Shapiro-Wilk W and p of ``metric`` in every condition; ``normal`` is p >= 0.05."""
    out = []
    for name in ordered_conditions(frame):
        values = frame.loc[frame["condition"] == name, metric].dropna().to_numpy(dtype=float) \
            if metric in frame else np.zeros(0)
        row: dict[str, Any] = {"condition": name, "n": int(values.size), "W": None, "p": None, "normal": None,
                               "note": None}
        if values.size < 3:
            row["note"] = "fewer than 3 values"
        elif np.ptp(values) <= _REL_TOL * max(1.0, float(np.abs(values).max())):
            row["note"] = f"all values equal ({values[0]:.6g}); not applicable"
        else:
            res = sps.shapiro(values)
            row.update(W=json_number(res.statistic), p=json_number(res.pvalue), normal=bool(res.pvalue >= ALPHA))
        out.append(row)
    return out


# --------------------------------------------------------------------------- repeated-measures ANOVA


def subject_cells(frame: pd.DataFrame, metric: str) -> tuple[pd.DataFrame, list[int], int]:
    """Complete subjects' values as a subjects x 8 table (ALL_CONDITIONS order), the excluded
    subjects and the number of subjects with any data."""
    data = frame[["subject", "condition", metric]].dropna()
    table = data.pivot(index="subject", columns="condition", values=metric).reindex(columns=CONDITION_NAMES)
    all_subjects = set(frame["subject"])
    complete = table.dropna()
    excluded = sorted(int(s) for s in all_subjects - set(complete.index))
    return complete, excluded, len(all_subjects)


def contrast_effects(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Exact 2x2x2 within-subject ANOVA from per-subject contrasts (each effect is a paired
    t-test of its +-1 contrast: F = t^2). Returns SS_effect, SS_error, F per effect name."""
    y = table.to_numpy(dtype=float)  # (n, 8)
    n = y.shape[0]
    signs = {f: np.array([1.0 if factor_levels(c)[f] == LEVELS[f][1] else -1.0 for c in ALL_CONDITIONS])
             for f in FACTORS}
    out = {}
    for effect in EFFECTS:
        weights = np.prod([signs[f] for f in effect], axis=0)
        scores = y @ weights  # (n,)
        mean = float(scores.mean())
        ss_effect = n * mean**2 / len(weights)
        ss_error = float(((scores - mean) ** 2).sum()) / len(weights)
        out[":".join(effect)] = {"ss_effect": ss_effect, "ss_error": ss_error, "mean_contrast": mean,
                                 "sd_contrast": float(scores.std(ddof=1)) if n > 1 else math.nan}
    return out


def rm_anova(frame: pd.DataFrame, metric: str) -> dict[str, Any]:
    """Three-way repeated-measures ANOVA of ``metric`` (factors control, haptics, arm B).

    Subjects lacking a value in any of the eight conditions (e.g. a failed trial has no
    completion time) are left out, with a note. Returns ``effects``: one dict per main effect and
    interaction with F, df1, df2, p, eta_p2 (partial eta squared), significant, note."""
    result: dict[str, Any] = {"metric": metric, "label": METRIC_LABELS.get(metric, metric),
                              "method": "statsmodels AnovaRM, within: control, haptics, arm_b",
                              "n_subjects": 0, "excluded_subjects": [], "effects": [], "level_means": {},
                              "notes": []}
    if frame.empty or metric not in frame:
        result["notes"].append(f"no {metric} data")
        return result
    table, excluded, n_all = subject_cells(frame, metric)
    n = int(table.shape[0])
    result.update(n_subjects=n, excluded_subjects=excluded)
    if excluded:
        result["notes"].append(f"{len(excluded)} of {n_all} subjects left out (a condition without a value): "
                               f"{', '.join(map(str, excluded))}")
    if n < 2:
        result["notes"].append("fewer than two complete subjects; ANOVA not run")
        return result
    values = table.to_numpy(dtype=float)
    scale = float(np.abs(values - values.mean()).max())
    for f in FACTORS:
        cols = [c.name for c in ALL_CONDITIONS]
        means = {}
        for level in LEVELS[f]:
            picked = [i for i, c in enumerate(cols) if factor_levels(c)[f] == level]
            means[level] = float(values[:, picked].mean())
        result["level_means"][f] = means
    if scale == 0.0:
        result["notes"].append(f"{metric} has no variation (every value is {values.flat[0]:.6g}); ANOVA undefined")
        return result
    exact = contrast_effects(table)
    anova_table = None
    try:
        from statsmodels.stats.anova import AnovaRM

        long = table.reset_index().melt(id_vars="subject", var_name="condition", value_name="y")
        for f in FACTORS:
            long[f] = [factor_levels(c)[f] for c in long["condition"]]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            anova_table = AnovaRM(long, "y", "subject", within=list(FACTORS)).fit().anova_table
    except Exception as exc:  # pragma: no cover - statsmodels refused the data; exact values still reported
        result["notes"].append(f"AnovaRM failed ({exc}); values from the exact contrasts")
    tol = _REL_TOL * scale * 8
    df1, df2 = 1.0, float(n - 1)
    for effect in EFFECTS:
        name = ":".join(effect)
        e = exact[name]
        row: dict[str, Any] = {"effect": name, "label": " x ".join(FACTOR_LABELS[f] for f in effect),
                               "df1": df1, "df2": df2, "F": None, "p": None, "eta_p2": None,
                               "significant": None, "note": None}
        zero_error = not (e["sd_contrast"] > tol)
        zero_effect = abs(e["mean_contrast"]) <= tol
        if zero_error and zero_effect:
            row["note"] = "no variation in this contrast (effect and error both zero); F undefined"
        elif zero_error:
            row.update(F=math.inf, p=0.0, eta_p2=1.0, significant=True,
                       note="every subject shows exactly the same difference (zero error variance); F infinite")
        else:
            if anova_table is not None and name in anova_table.index:
                F = float(anova_table.loc[name, "F Value"])
                p = float(anova_table.loc[name, "Pr > F"])
            else:
                F = e["ss_effect"] / (e["ss_error"] / df2)
                p = float(sps.f.sf(F, df1, df2))
            row.update(F=F, p=p, eta_p2=F * df1 / (F * df1 + df2), significant=bool(p < ALPHA))
        result["effects"].append(row)
    return result


def significance_mark(p: float | None) -> str:
    if p is None:
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else "n.s."


# --------------------------------------------------------------------------- everything
