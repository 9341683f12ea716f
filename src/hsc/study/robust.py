"""Statistics beside the paper's ANOVA for data that are not normal (docs/study.md, "Statistics").

The paper ran three-way repeated-measures ANOVAs after all its data passed Shapiro-Wilk. Where a
study's cells fail it, these give routes that do not assume normal cells:

* :func:`art_anova`: the aligned rank transform (Wobbrock, Findlater, Gergle & Higgins, CHI 2011)
  for the 2x2x2 within-subject design. For each effect E the responses are aligned, y - (cell mean)
  + (E's estimated term from the cell means), all aligned values are rounded to
  :data:`ART_RANK_DIGITS` decimals and ranked together (average ranks for ties; the rounding, as in
  ARTool, keeps values that are equal but for floating-point noise tied), and the full-factorial
  repeated-measures ANOVA of the ranks gives the test of E
  (only E's row is kept). Each factor has two levels, so that ANOVA is exact from the per-subject
  contrasts (F = t^2 of the contrast, as in :func:`hsc.study.stats.contrast_effects`). A check that
  the alignment stripped the other effects (their F on the aligned, unranked data is ~0) is kept.
* :func:`mixed_model`: a linear mixed model, y ~ control * haptics * arm_b + (1 | subject)
  (statsmodels MixedLM); factors coded -1/2, +1/2 so each coefficient is the difference between
  the levels (interactions: difference of differences); estimates, standard errors and Wald
  intervals from the REML fit; each effect's p from the likelihood-ratio test of the maximum-
  likelihood (ML) fits with and without its term, chi-square with 1 df (a REML likelihood cannot
  compare models with different fixed effects, and the Wald z test is too liberal with few subjects).
* :func:`count_model`: collisions as counts, Poisson GEE with the subject as cluster and an
  exchangeable working correlation (statsmodels), main effects; rate ratios with robust
  (sandwich) 95 % intervals. A factor level with no event at all makes its log rate ratio
  -infinity; the model then uses only the other level's data and the factor gets an exact sign
  test on the per-subject counts instead.
* :func:`posthoc`: the 28 pairwise comparisons of the eight conditions by one test, the Wilcoxon
  signed-rank test or the paired t-test (the analysis plan declares which), Holm-corrected over the
  28 pairs (:func:`holm`; hsc.study.planned applies the plan's families), with Cohen's d_z.
* :func:`effect_sizes`: per ANOVA effect, partial eta squared with a 95 % interval from the
  noncentral F distribution (Steiger 2004) and d_z of the effect's contrast with a 95 % interval
  from the noncentral t distribution.

All take the study frame of :func:`hsc.study.stats.study_frame` and return JSON-ready dicts.
"""

from __future__ import annotations

import math
import warnings
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize
from scipy import stats as sps

from hsc.conditions import ALL_CONDITIONS
from hsc.study.stats import ALPHA, EFFECTS, FACTOR_LABELS, FACTORS, LEVELS, factor_levels, json_number, subject_cells

__all__ = ["ART_RANK_DIGITS", "POSTHOC_TESTS", "art_anova", "count_model", "effect_sizes", "holm", "mixed_model",
           "posthoc", "robust_analysis"]

ART_RANK_DIGITS = 8
"""Decimals the aligned values are rounded to before ranking: ARTool's default
(``rank.comparison.digits = -floor(log10(sqrt(.Machine$double.eps)))`` = 8), so that aligned values
equal but for floating-point noise (e.g. 0.1 + 0.2 against 0.3) tie."""
POSTHOC_TESTS = ("wilcoxon", "t")

# +-1 sign of each condition (ALL_CONDITIONS order) per factor: +1 at the factor's second level
SIGNS: dict[str, np.ndarray] = {f: np.array([1.0 if factor_levels(c)[f] == LEVELS[f][1] else -1.0
                                             for c in ALL_CONDITIONS]) for f in FACTORS}


def _weights(effect: tuple[str, ...]) -> np.ndarray:
    return np.prod([SIGNS[f] for f in effect], axis=0)


def _contrast_test(y: np.ndarray, weights: np.ndarray) -> tuple[float, float, float, float]:
    """(F, p, mean contrast, sd contrast) of a 2-level within-subject effect from the per-subject
    contrast y @ weights (y: subjects x 8): F = t^2 with df (1, n - 1)."""
    scores = y @ weights
    n = scores.size
    mean, sd = float(scores.mean()), float(scores.std(ddof=1))
    if not sd > 1e-12 * max(1.0, abs(mean)):
        return (math.inf if abs(mean) > 1e-12 else math.nan), (0.0 if abs(mean) > 1e-12 else math.nan), mean, sd
    t = mean / (sd / math.sqrt(n))
    F = t * t
    return F, float(sps.f.sf(F, 1, n - 1)), mean, sd


def effect_term(y: np.ndarray, effect: tuple[str, ...]) -> np.ndarray:
    """E's estimated term per condition (8,) from the cell means (inclusion-exclusion over the
    marginal means of E's factors): for a main effect A, mean(A level) - grand mean; for A x B,
    mean(AB) - mean(A) - mean(B) + grand mean; likewise for A x B x C."""
    cell = y.mean(axis=0)  # (8,)
    term = np.zeros(8)
    for k in range(len(effect) + 1):
        for sub in combinations(effect, k):
            # marginal mean over the factors not in `sub`, expanded to the eight conditions
            keys = [tuple(factor_levels(c)[f] for f in sub) for c in ALL_CONDITIONS]
            marg = np.array([cell[[i for i, kk in enumerate(keys) if kk == key]].mean() for key in keys])
            term += (-1) ** (len(effect) - k) * marg
    return term


def aligned(y: np.ndarray, effect: tuple[str, ...]) -> np.ndarray:
    """Aligned responses (subjects x 8) for ``effect``: residual from the cell mean + E's term."""
    return y - y.mean(axis=0) + effect_term(y, effect)


def art_ranks(a: np.ndarray) -> np.ndarray:
    """Average ranks of all aligned values together, after rounding to :data:`ART_RANK_DIGITS` decimals."""
    return sps.rankdata(np.round(a, ART_RANK_DIGITS), method="average").reshape(a.shape)


def art_anova(frame: pd.DataFrame, metric: str) -> dict[str, Any]:
    """Aligned-rank-transform ANOVA of ``metric`` (module docstring). ``effects``: F(1, n-1), p,
    partial eta squared per effect; ``alignment_check``: largest F of a non-target effect on the
    aligned (unranked) values (about 0 when the alignment is right)."""
    out: dict[str, Any] = {"metric": metric, "method": "aligned rank transform (Wobbrock et al. 2011), "
                           "2x2x2 within; ANOVA of the ranks by per-subject contrasts",
                           "n_subjects": 0, "effects": [], "alignment_check": None, "tie_share": None, "notes": []}
    if frame.empty or metric not in frame:
        out["notes"].append(f"no {metric} data")
        return out
    table, excluded, _ = subject_cells(frame, metric)
    y = table.to_numpy(dtype=float)
    n = y.shape[0]
    out["n_subjects"] = n
    if excluded:
        out["notes"].append(f"{len(excluded)} subjects without all eight cells left out")
    if n < 3 or np.ptp(y) == 0.0:
        out["notes"].append("fewer than three subjects or no variation; not run")
        return out
    _, counts = np.unique(np.round(y, ART_RANK_DIGITS), return_counts=True)
    out["tie_share"] = float(counts.max() / y.size)  # share of the most common value (e.g. zero counts)
    worst = 0.0
    for effect in EFFECTS:
        a = aligned(y, effect)
        for other in EFFECTS:
            if other != effect:
                F_other = _contrast_test(a, _weights(other))[0]
                if math.isfinite(F_other):
                    worst = max(worst, F_other)
        ranks = art_ranks(a)
        F, p, _, _ = _contrast_test(ranks, _weights(effect))
        eta = F / (F + n - 1) if math.isfinite(F) else (1.0 if math.isinf(F) else math.nan)
        out["effects"].append({"effect": ":".join(effect), "label": " x ".join(FACTOR_LABELS[f] for f in effect),
                               "df1": 1.0, "df2": float(n - 1), "F": json_number(F), "p": json_number(p),
                               "eta_p2": json_number(eta),
                               "significant": None if p is None or math.isnan(p) else bool(p < ALPHA)})
    out["alignment_check"] = worst
    return out


def _codes(long: pd.DataFrame) -> pd.DataFrame:
    """-1/2 / +1/2 codes of the factors and their products (columns c, h, r, c_h, ...)."""
    codes = pd.DataFrame(index=long.index)
    short = {"control": "c", "haptics": "h", "arm_b": "r"}
    for f in FACTORS:
        codes[short[f]] = np.where(long[f] == LEVELS[f][1], 0.5, -0.5)
    for effect in EFFECTS[3:]:
        name = "_".join(short[f] for f in effect)
        codes[name] = np.prod([codes[short[f]] for f in effect], axis=0)  # coefficient: difference of differences
    return codes


def _long(table: pd.DataFrame) -> pd.DataFrame:
    long = table.reset_index().melt(id_vars="subject", var_name="condition", value_name="y")
    for f in FACTORS:
        long[f] = [factor_levels(c)[f] for c in long["condition"]]
    return long


def _ml_loglik(y: np.ndarray, X: pd.DataFrame, groups: np.ndarray) -> tuple[float, bool]:
    """Log-likelihood of the maximum-likelihood (not REML) fit of y ~ X + (1 | group), and whether it converged."""
    import statsmodels.api as sm

    fit = sm.MixedLM(y, X, groups=groups).fit(reml=False)
    return float(fit.llf), bool(fit.converged)


def lr_test(y: np.ndarray, X: pd.DataFrame, groups: np.ndarray, column: str, full_llf: float
            ) -> tuple[float, float, bool]:
    """Likelihood-ratio test of the fixed effect ``column``: the ML fits with and without it,
    LR = 2 (llf_full - llf_reduced), p from chi-square with 1 df. Returns (LR, p, converged)."""
    reduced, converged = _ml_loglik(y, X.drop(columns=[column]), groups)
    lr = max(0.0, 2.0 * (full_llf - reduced))  # an optimiser's round-off must not make it negative
    return lr, float(sps.chi2.sf(lr, 1)), converged


def mixed_model(frame: pd.DataFrame, metric: str) -> dict[str, Any]:
    """Linear mixed model of ``metric`` with a random intercept per subject (module docstring).
    ``effects``: estimate (difference between levels; interactions scaled likewise), SE and Wald
    95 % CI from the REML fit; ``lr`` (chi-square, 1 df) and ``p`` of the likelihood-ratio test
    between ML fits per effect; ``variance``: the REML subject and residual variances."""
    out: dict[str, Any] = {"metric": metric, "method": "statsmodels MixedLM, y ~ control*haptics*arm_b "
                           "+ (1 | subject), factors coded -1/2, +1/2; estimates and Wald 95 % CI from REML, p from "
                           "likelihood-ratio tests of ML fits (chi-square, 1 df)", "n_subjects": 0, "effects": [],
                           "variance": {}, "notes": []}
    if frame.empty or metric not in frame:
        out["notes"].append(f"no {metric} data")
        return out
    table, _, _ = subject_cells(frame, metric)
    n = int(table.shape[0])
    out["n_subjects"] = n
    if n < 3 or float(np.ptp(table.to_numpy(dtype=float))) == 0.0:
        out["notes"].append("fewer than three subjects or no variation; not fitted")
        return out
    import statsmodels.api as sm

    long = _long(table)
    X = sm.add_constant(_codes(long))
    y, groups = long["y"].to_numpy(float), long["subject"].to_numpy()
    converged = True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fit = sm.MixedLM(y, X, groups=groups).fit(reml=True)
            full_llf, ok = _ml_loglik(y, X, groups)
            converged &= ok
            names = list(X.columns)[1:]
            tests = {}
            for col in names:
                lr, p, ok = lr_test(y, X, groups, col, full_llf)
                tests[col] = (lr, p)
                converged &= ok
        except Exception as exc:  # pragma: no cover - singular data
            out["notes"].append(f"MixedLM failed: {exc}")
            return out
    ci = fit.conf_int(alpha=0.05)
    for effect, col in zip(EFFECTS, names, strict=True):
        lr, p = tests[col]
        out["effects"].append({"effect": ":".join(effect), "label": " x ".join(FACTOR_LABELS[f] for f in effect),
                               "estimate": json_number(fit.fe_params[col]), "se": json_number(fit.bse_fe[col]),
                               "z": json_number(fit.tvalues[col]), "lr": json_number(lr), "df": 1.0,
                               "p": json_number(p), "p_wald": json_number(fit.pvalues[col]),
                               "ci_low": json_number(ci.loc[col, 0]), "ci_high": json_number(ci.loc[col, 1])})
    out["variance"] = {"subject": json_number(float(fit.cov_re.iloc[0, 0])), "residual": json_number(float(fit.scale))}
    if not (fit.converged and converged):
        out["notes"].append("MixedLM did not report convergence")
    return out


def count_model(frame: pd.DataFrame, metric: str = "collisions") -> dict[str, Any]:
    """Poisson GEE of the counts ``metric`` (module docstring). ``effects`` per factor: rate ratio
    (second level / first), robust 95 % CI, Wald p; or, for a factor with a level without events,
    the exact sign test of the per-subject counts (subjects with more events at the first level
    against those with more at the second)."""
    out: dict[str, Any] = {"metric": metric, "method": "statsmodels GEE, Poisson, log link, exchangeable "
                           "working correlation within subject, robust SE; main effects", "n_subjects": 0,
                           "effects": [], "model_on": "all trials", "notes": []}
    if frame.empty or metric not in frame:
        out["notes"].append(f"no {metric} data")
        return out
    table, _, _ = subject_cells(frame, metric)
    long = _long(table)
    out["n_subjects"] = int(table.shape[0])
    y = long["y"].to_numpy(float)
    if np.any(y < 0) or np.any(y != np.round(y)):
        out["notes"].append(f"{metric} is not a count")
        return out
    if y.sum() == 0:
        out["notes"].append(f"no {metric} at all; no model")
        return out
    modelled = []
    keep = np.ones(len(long), dtype=bool)
    for f in FACTORS:
        totals = {lv: float(y[(long[f] == lv).to_numpy()].sum()) for lv in LEVELS[f]}
        if min(totals.values()) == 0.0:
            per_subject = long.assign(sign=np.where(long[f] == LEVELS[f][1], 1.0, -1.0) * long["y"])
            diff = per_subject.groupby("subject")["sign"].sum().to_numpy()
            more_second, more_first = int((diff > 0).sum()), int((diff < 0).sum())
            p = float(sps.binomtest(more_second, more_second + more_first).pvalue) if more_first + more_second \
                else math.nan
            out["effects"].append({"effect": f, "label": FACTOR_LABELS[f], "rate_ratio": 0.0 if totals[LEVELS[f][1]]
                                   == 0.0 else math.inf, "ci_low": None, "ci_high": None, "p": json_number(p),
                                   "test": f"exact sign test ({more_first} subjects more at {LEVELS[f][0]}, "
                                   f"{more_second} more at {LEVELS[f][1]})", "totals": totals})
            keep &= (long[f] == max(totals, key=lambda k: totals[k])).to_numpy()
        else:
            modelled.append(f)
    if modelled:
        import statsmodels.api as sm

        part = long[keep]
        if part["y"].sum() == 0 or part["subject"].nunique() < 3:
            out["notes"].append("too few events or subjects for the GEE")
        else:
            codes = pd.DataFrame({f: np.where(part[f] == LEVELS[f][1], 1.0, 0.0) for f in modelled},
                                 index=part.index)
            X = sm.add_constant(codes, has_constant="add")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit = sm.GEE(part["y"].to_numpy(float), X, groups=part["subject"].to_numpy(),
                             family=sm.families.Poisson(), cov_struct=sm.cov_struct.Exchangeable()).fit()
            ci = fit.conf_int(alpha=0.05)
            for f in modelled:
                out["effects"].append({"effect": f, "label": FACTOR_LABELS[f],
                                       "rate_ratio": json_number(math.exp(fit.params[f])),
                                       "ci_low": json_number(math.exp(ci.loc[f, 0])),
                                       "ci_high": json_number(math.exp(ci.loc[f, 1])),
                                       "p": json_number(fit.pvalues[f]), "test": "GEE Wald z (robust)"})
            if not keep.all():
                out["model_on"] = "the trials at the levels with events: " + ", ".join(
                    f"{f} = {long.loc[keep, f].iloc[0]}" for f in FACTORS if f not in modelled)
    order = {f: i for i, f in enumerate(FACTORS)}
    out["effects"].sort(key=lambda e: order[e["effect"]])
    return out


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjusted p values (same order as given; NaN stays NaN)."""
    p = np.asarray(pvalues, dtype=float)
    valid = np.flatnonzero(~np.isnan(p))
    adjusted = np.full(p.shape, np.nan)
    m = valid.size
    running = 0.0
    for rank, i in enumerate(valid[np.argsort(p[valid], kind="stable")]):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted.tolist()


def _dz_interval(dz: float, n: int, confidence: float = 0.95) -> tuple[float | None, float | None]:
    """CI of Cohen's d_z from the noncentral t distribution of t = d_z sqrt(n), df n - 1."""
    if not math.isfinite(dz) or n < 2:
        return None, None
    t, df, root = dz * math.sqrt(n), n - 1, math.sqrt(n)
    lo_q, hi_q = 0.5 + confidence / 2, 0.5 - confidence / 2

    spread = 8.0 * math.sqrt(1.0 + t * t / (2.0 * df))  # ~8 SD of the noncentral t around its centre

    def solve(q: float) -> float | None:
        f = lambda nc: float(sps.nct.cdf(t, df, nc)) - q  # noqa: E731 - decreasing in nc
        grid = np.linspace(t - spread, t + spread, 161)
        values = np.array([f(nc) for nc in grid])
        ok = np.isfinite(values)
        for i in range(len(grid) - 1):  # the first finite sign change
            if ok[i] and ok[i + 1] and values[i] * values[i + 1] <= 0:
                return float(optimize.brentq(f, grid[i], grid[i + 1])) / root
        return None

    return solve(lo_q), solve(hi_q)


def _eta_interval(F: float, df2: float, confidence: float = 0.95) -> tuple[float | None, float | None]:
    """CI of partial eta squared from the noncentral F(1, df2) (Steiger 2004): the bounds of the
    noncentrality lambda, eta^2 = lambda / (lambda + df1 + df2 + 1)."""
    if not math.isfinite(F):
        return None, None
    df1 = 1.0
    tail = (1.0 - confidence) / 2

    def bound(q: float) -> float:
        f = lambda lam: float(sps.ncf.sf(F, df1, df2, lam)) - q  # noqa: E731 - increasing in lambda
        if f(0.0) >= 0.0:
            return 0.0
        hi = max(10.0, 4.0 * F)
        while f(hi) < 0.0:
            hi *= 2.0
        return float(optimize.brentq(f, 0.0, hi))

    lam_lo, lam_hi = bound(tail), bound(1.0 - tail)
    return lam_lo / (lam_lo + df1 + df2 + 1.0), lam_hi / (lam_hi + df1 + df2 + 1.0)


def effect_sizes(frame: pd.DataFrame, metric: str) -> dict[str, Any]:
    """Per ANOVA effect: partial eta squared and d_z of the per-subject contrast (difference of the
    level means per subject: second level minus first), each with a 95 % interval."""
    out: dict[str, Any] = {"metric": metric, "effects": [], "notes": []}
    if frame.empty or metric not in frame:
        return out
    table, _, _ = subject_cells(frame, metric)
    y = table.to_numpy(dtype=float)
    n = y.shape[0]
    if n < 3:
        out["notes"].append("fewer than three subjects")
        return out
    for effect in EFFECTS:
        F, _, mean, sd = _contrast_test(y, _weights(effect))
        dz = mean / sd if sd > 0 else math.nan
        d_lo, d_hi = _dz_interval(dz, n)
        eta = F / (F + n - 1) if math.isfinite(F) else math.nan
        e_lo, e_hi = _eta_interval(F, n - 1)
        out["effects"].append({"effect": ":".join(effect), "label": " x ".join(FACTOR_LABELS[f] for f in effect),
                               "eta_p2": json_number(eta), "eta_ci_low": json_number(e_lo),
                               "eta_ci_high": json_number(e_hi),
                               "dz": json_number(dz), "dz_ci_low": json_number(d_lo), "dz_ci_high": json_number(d_hi)})
    return out


def posthoc(frame: pd.DataFrame, metric: str, test: str = "wilcoxon") -> dict[str, Any]:
    """All pairs of conditions (A, B) by the one ``test``: ``"wilcoxon"`` (signed-rank, two-sided;
    zero differences dropped, scipy's default) or ``"t"`` (paired t, df n - 1). Per pair: mean
    difference B - A, the statistic (W or t), p, ``p_holm`` (Holm over the pairs of this metric)
    and d_z = mean / SD of the differences."""
    if test not in POSTHOC_TESTS:
        raise ValueError(f"post-hoc test must be one of {POSTHOC_TESTS}, got {test!r}")
    out: dict[str, Any] = {"metric": metric, "test": test, "pairs": [], "notes": []}
    if frame.empty or metric not in frame:
        return out
    table, _, _ = subject_cells(frame, metric)
    n = int(table.shape[0])
    out["n_subjects"] = n
    if n < 3:
        out["notes"].append("fewer than three subjects")
        return out
    rows = []
    for a, b in combinations(list(table.columns), 2):
        d = table[b].to_numpy(float) - table[a].to_numpy(float)
        sd = float(d.std(ddof=1))
        statistic, p = math.nan, math.nan
        if test == "t" and sd > 0:
            res = sps.ttest_rel(table[b], table[a])
            statistic, p = float(res.statistic), float(res.pvalue)
        elif test == "wilcoxon" and np.any(d != 0):
            res = sps.wilcoxon(table[b], table[a])
            statistic, p = float(res.statistic), float(res.pvalue)
        rows.append({"a": a, "b": b, "mean_diff": float(d.mean()), "statistic": statistic, "p": p,
                     "dz": float(d.mean()) / sd if sd > 0 else math.nan})
    for row, adj in zip(rows, holm([r["p"] for r in rows]), strict=True):
        row["p_holm"] = adj
    out["pairs"] = [{k: (json_number(v) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]
    return out


def robust_analysis(frame: pd.DataFrame, metrics: list[str]) -> dict[str, Any]:
    """ART, mixed model and effect sizes for ``metrics`` (the count model for collisions); the
    post-hoc pairs are the analysis plan's (hsc.study.planned)."""
    out: dict[str, Any] = {}
    for m in metrics:
        if m not in frame or not frame[m].notna().any():
            continue
        entry = {"art": art_anova(frame, m), "lmm": mixed_model(frame, m), "effect_sizes": effect_sizes(frame, m)}
        if m == "collisions":
            entry["count_model"] = count_model(frame, m)
        out[m] = entry
    return out
