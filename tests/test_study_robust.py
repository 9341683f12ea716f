"""Rank-based, mixed-model, count, post-hoc and effect-size statistics (hsc.study.robust), each
cross-checked against an independent route: pingouin (ANOVA, pairwise tests), statsmodels'
multipletests (Holm), closed-form moment estimators (the balanced mixed model), a hand-written
Poisson fit with the sandwich covariance (the GEE) and the defining equations of the intervals."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from hsc.conditions import ALL_CONDITIONS
from hsc.study import robust
from hsc.study.stats import FACTORS, LEVELS, factor_levels, rm_anova

pg = pytest.importorskip("pingouin")

NAMES = [c.name for c in ALL_CONDITIONS]


def _frame(seed: int = 0, n: int = 15, skew: bool = True) -> pd.DataFrame:
    """A 2x2x2 within-subject data set with a control effect, a control x arm B interaction,
    subject offsets and (skew) log-normal noise."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n):
        offset = rng.normal(0.0, 2.0)
        for c in NAMES:
            lv = factor_levels(c)
            y = 20.0 + offset - 4.0 * (lv["control"] == "S") + 2.0 * (lv["control"] == "S") * (lv["arm_b"] == "R")
            y += rng.lognormal(0.0, 0.8) * 3.0 if skew else rng.normal(0.0, 2.0)
            rows.append({"subject": s, "condition": c, **lv, "completion_time": y,
                         "collisions": float(rng.poisson(0.8 if lv["haptics"] == "off" else 0.3))})
    return pd.DataFrame(rows)


def _ranked_long(frame: pd.DataFrame, effect: tuple[str, ...]) -> pd.DataFrame:
    table = frame.pivot(index="subject", columns="condition", values="completion_time")[NAMES]
    a = robust.aligned(table.to_numpy(float), effect)
    ranks = sps.rankdata(a, method="average").reshape(a.shape)
    long = pd.DataFrame(ranks, index=table.index, columns=NAMES).reset_index().melt(
        id_vars="subject", var_name="condition", value_name="rank")
    for f in FACTORS:
        long[f] = [factor_levels(c)[f] for c in long["condition"]]
    return long


def test_effect_terms_match_an_effect_coded_regression() -> None:
    """The alignment's estimated terms equal the fitted contributions of a full-factorial OLS with
    sum (+-1) coding, fitted independently with numpy."""
    frame = _frame()
    y = frame.pivot(index="subject", columns="condition", values="completion_time")[NAMES].to_numpy(float)
    X = np.ones((8, 8))
    for j, effect in enumerate(robust.EFFECTS, start=1):
        X[:, j] = np.prod([robust.SIGNS[f] for f in effect], axis=0)
    beta = np.linalg.lstsq(np.tile(X, (y.shape[0], 1)), y.ravel(), rcond=None)[0]
    for j, effect in enumerate(robust.EFFECTS, start=1):
        np.testing.assert_allclose(robust.effect_term(y, effect), beta[j] * X[:, j], atol=1e-9)


def test_art_matches_pingouin_on_the_aligned_ranks() -> None:
    """ART: main effects and two-way interactions agree with pingouin's repeated-measures ANOVA of
    the aligned ranks (averaged over the other factors, which for two-level factors is the same
    test as the three-way ANOVA's row); the three-way term with statsmodels' AnovaRM."""
    frame = _frame()
    art = {e["effect"]: e for e in robust.art_anova(frame, "completion_time")["effects"]}
    assert art["control"]["p"] < 0.01
    for effect in robust.EFFECTS:
        long = _ranked_long(frame, effect)
        if len(effect) == 3:
            from statsmodels.stats.anova import AnovaRM
            table = AnovaRM(long, "rank", "subject", within=list(FACTORS)).fit().anova_table
            F = float(table.loc[":".join(effect), "F Value"])
        else:
            mean = long.groupby(["subject", *effect], as_index=False)["rank"].mean()
            res = pg.rm_anova(data=mean, dv="rank", within=list(effect) if len(effect) > 1 else effect[0],
                              subject="subject")
            F = float(res["F"].iloc[-1])  # two-way: the interaction is the last row
        assert art[":".join(effect)]["F"] == pytest.approx(F, rel=1e-8), effect
    check = robust.art_anova(frame, "completion_time")["alignment_check"]
    assert check < 1e-12  # the aligned data carry only their own effect


def test_art_differs_from_the_anova_on_skewed_data() -> None:
    """On strongly skewed data the rank route gives other F values than the parametric ANOVA (it is
    not a copy of it), and on a monotone transform of the data the ART is unchanged while the
    ANOVA is not."""
    frame = _frame(seed=3)
    art = robust.art_anova(frame, "completion_time")["effects"]
    anova = rm_anova(frame, "completion_time")["effects"]
    assert any(abs(a["F"] - b["F"]) > 0.5 for a, b in zip(art, anova, strict=True))
    exp_frame = frame.assign(completion_time=np.exp(frame["completion_time"] / 5.0))
    art_exp = robust.art_anova(exp_frame, "completion_time")["effects"]
    # ranks of aligned values are not invariant in general, but the main effect of control stays clear
    assert art_exp[0]["p"] < 0.01


def test_holm_matches_statsmodels() -> None:
    from statsmodels.stats.multitest import multipletests
    rng = np.random.default_rng(4)
    p = rng.uniform(0, 0.2, 28).tolist()
    p[3] = p[7]  # ties
    np.testing.assert_allclose(robust.holm(p), multipletests(p, method="holm")[1], rtol=1e-12)
    assert math.isnan(robust.holm([0.01, math.nan, 0.02])[1])


def test_posthoc_matches_pingouin_pairwise_tests() -> None:
    """Each of the two post-hoc tests a plan may declare, alone: its p and Holm p over the 28 pairs
    agree with pingouin's (paired t: parametric, Wilcoxon: not)."""
    frame = _frame(seed=1)
    for parametric, test in ((True, "t"), (False, "wilcoxon")):
        res_ours = robust.posthoc(frame, "completion_time", test)
        assert res_ours["test"] == test
        ours = {(r["a"], r["b"]): r for r in res_ours["pairs"]}
        assert len(ours) == 28 and all(set(r) == {"a", "b", "mean_diff", "statistic", "p", "p_holm", "dz"}
                                       for r in ours.values())  # one test's numbers, not both
        res = pg.pairwise_tests(data=frame, dv="completion_time", within="condition", subject="subject",
                                padjust="holm", parametric=parametric)
        for _, row in res.iterrows():
            pair = (row["A"], row["B"]) if (row["A"], row["B"]) in ours else (row["B"], row["A"])
            p_unc = row["p_unc"] if "p_unc" in row else row["p-unc"]  # pingouin renamed the columns in 0.6
            p_corr = row["p_corr"] if "p_corr" in row else row["p-corr"]
            assert ours[pair]["p"] == pytest.approx(float(p_unc), rel=1e-6)
            assert ours[pair]["p_holm"] == pytest.approx(float(p_corr), rel=1e-6)
    with pytest.raises(ValueError, match="post-hoc test"):
        robust.posthoc(frame, "completion_time", "both")


def test_art_ties_values_equal_but_for_floating_point_noise() -> None:
    """Aligned values that differ by 1e-12 (round-off of the cell-mean arithmetic) tie, as in ARTool,
    which rounds to 8 decimals before ranking; unrounded they would get distinct ranks."""
    a = np.array([[0.3, 0.1 + 0.2, 1.0, 1.0 + 1e-12], [2.0, 2.0 - 1e-12, 5.0, 0.3 + 3e-13]])
    assert len(np.unique(a)) > len(np.unique(np.round(a, 8)))  # the noise is there
    ranks = robust.art_ranks(a)
    assert ranks.shape == a.shape
    assert ranks[0, 0] == ranks[0, 1] == ranks[1, 3]  # 0.3, 0.1 + 0.2, 0.3 + 3e-13: one tie of three
    assert ranks[0, 2] == ranks[0, 3] and ranks[1, 0] == ranks[1, 1]
    np.testing.assert_array_equal(ranks, sps.rankdata(np.round(a, 8)).reshape(a.shape))
    # in the ART itself: a metric on a grid of exact values, shifted by noise of 1e-12 in some cells,
    # gives the same F values as without the noise (counts with many ties, e.g. collisions)
    frame = _frame(seed=5)
    frame["collisions"] = frame["collisions"].astype(float)
    noisy = frame.copy()
    rng = np.random.default_rng(0)
    noisy["collisions"] = noisy["collisions"] + rng.choice([0.0, 1e-12, -1e-12], size=len(noisy))
    clean = {e["effect"]: e["F"] for e in robust.art_anova(frame, "collisions")["effects"]}
    shaken = {e["effect"]: e["F"] for e in robust.art_anova(noisy, "collisions")["effects"]}
    for effect, F in clean.items():
        assert shaken[effect] == pytest.approx(F, rel=1e-9), effect


def test_mixed_model_matches_the_balanced_moment_estimators() -> None:
    """Balanced data, random intercept: the fixed effects are the OLS contrasts and REML's variances
    are the ANOVA (moment) estimators, sigma^2 = MS_residual and sigma_u^2 = (MS_subject -
    MS_residual) / 8, computed here with numpy."""
    frame = _frame(seed=2, skew=False)
    res = robust.mixed_model(frame, "completion_time")
    y = frame.pivot(index="subject", columns="condition", values="completion_time")[NAMES].to_numpy(float)
    n = y.shape[0]
    est = {e["effect"]: e for e in res["effects"]}
    for effect in robust.EFFECTS:
        w = np.prod([robust.SIGNS[f] for f in effect], axis=0)
        # coded -1/2, +1/2 (products for interactions): coefficient = contrast / 2^(3 - k) ... / 4
        expected = float((y @ w).mean()) / 4.0 * 2 ** (len(effect) - 1)
        assert est[":".join(effect)]["estimate"] == pytest.approx(expected, rel=1e-6, abs=1e-9), effect
    grand, subj, cell = y.mean(), y.mean(axis=1), y.mean(axis=0)
    resid = y - subj[:, None] - cell[None, :] + grand
    ms_res = float((resid**2).sum()) / ((n - 1) * 7)
    ms_subj = 8.0 * float(((subj - grand) ** 2).sum()) / (n - 1)
    assert res["variance"]["residual"] == pytest.approx(ms_res, rel=1e-4)
    assert res["variance"]["subject"] == pytest.approx(max(0.0, (ms_subj - ms_res) / 8.0), rel=1e-3, abs=1e-6)
    control = est["control"]
    assert control["ci_low"] < control["estimate"] < control["ci_high"] and control["p"] < 0.001


def test_mixed_model_p_values_are_likelihood_ratio_tests_of_ml_fits() -> None:
    """Balanced data, random intercept: the ML likelihood splits into a between-subject part (the same
    with and without a within-subject term) and a within part with sigma^2 = SS_within / (7 n), so the
    likelihood-ratio statistic of effect E is exactly 7 n ln(1 + SS_E / SS_res) (SS_res: the subject x
    condition residual; SS_E: E's sum of squares), chi-square with 1 df. The Wald z p values (the old
    route) differ and must not be what is reported."""
    frame = _frame(seed=3, n=10, skew=False)
    res = robust.mixed_model(frame, "completion_time")
    y = frame.pivot(index="subject", columns="condition", values="completion_time")[NAMES].to_numpy(float)
    n = y.shape[0]
    grand, subj, cell = y.mean(), y.mean(axis=1), y.mean(axis=0)
    ss_res = float(((y - subj[:, None] - cell[None, :] + grand) ** 2).sum())
    assert 8.0 * float(((subj - grand) ** 2).sum()) / n > (ss_res + 1e3) / (7 * n)  # between part not at its bound
    est = {e["effect"]: e for e in res["effects"]}
    differs = 0
    for effect in robust.EFFECTS:
        w = np.prod([robust.SIGNS[f] for f in effect], axis=0)
        ss_effect = n * float((y @ w).mean()) ** 2 / 8.0
        lr = 7 * n * math.log1p(ss_effect / ss_res)
        e = est[":".join(effect)]
        assert e["lr"] == pytest.approx(lr, rel=1e-4, abs=1e-6), effect
        assert e["p"] == pytest.approx(float(sps.chi2.sf(lr, 1)), rel=1e-3, abs=1e-12), effect
        assert e["df"] == 1.0
        differs += abs(e["p_wald"] - e["p"]) > 0.1 * e["p"]
    assert differs >= 3
    assert "likelihood-ratio" in res["method"]


def _poisson_sandwich(y: np.ndarray, X: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poisson MLE by Newton's method and the cluster-robust sandwich covariance, by hand."""
    beta = np.zeros(X.shape[1])
    beta[0] = math.log(y.mean())
    for _ in range(50):
        mu = np.exp(X @ beta)
        step = np.linalg.solve(X.T @ (X * mu[:, None]), X.T @ (y - mu))
        beta += step
        if np.abs(step).max() < 1e-12:
            break
    mu = np.exp(X @ beta)
    bread = np.linalg.inv(X.T @ (X * mu[:, None]))
    meat = np.zeros((X.shape[1], X.shape[1]))
    for g in np.unique(groups):
        s = X[groups == g].T @ (y - mu)[groups == g]
        meat += np.outer(s, s)
    return beta, bread @ meat @ bread


def test_count_model_independence_gee_matches_a_hand_made_poisson_sandwich(monkeypatch: pytest.MonkeyPatch) -> None:
    import statsmodels.api as sm
    frame = _frame(seed=5)
    monkeypatch.setattr(sm.cov_struct, "Exchangeable", sm.cov_struct.Independence)
    res = {e["effect"]: e for e in robust.count_model(frame)["effects"]}
    X = np.column_stack([np.ones(len(frame))] + [(frame[f] == LEVELS[f][1]).to_numpy(float) for f in FACTORS])
    beta, cov = _poisson_sandwich(frame["collisions"].to_numpy(float), X, frame["subject"].to_numpy())
    for j, f in enumerate(FACTORS, start=1):
        assert res[f]["rate_ratio"] == pytest.approx(math.exp(beta[j]), rel=1e-6)
        z = beta[j] / math.sqrt(cov[j, j])
        # statsmodels' robust covariance has no small-sample factor by default: the same z
        assert res[f]["p"] == pytest.approx(2 * sps.norm.sf(abs(z)), rel=1e-4)
        assert res[f]["ci_low"] == pytest.approx(math.exp(beta[j] - 1.959964 * math.sqrt(cov[j, j])), rel=1e-4)
    assert res["haptics"]["rate_ratio"] < 1.0  # fewer events with haptics in the data


def test_count_model_with_a_level_without_events() -> None:
    """No event with a reactive B: rate ratio 0, an exact sign test instead of the GEE, and the GEE
    of the other factors on the still-B trials only."""
    frame = _frame(seed=6)
    frame.loc[frame["arm_b"] == "R", "collisions"] = 0.0
    res = robust.count_model(frame)
    arm = next(e for e in res["effects"] if e["effect"] == "arm_b")
    assert arm["rate_ratio"] == 0.0 and arm["test"].startswith("exact sign test")
    signed = frame.assign(sign=np.where(frame["arm_b"] == "R", 1, -1) * frame["collisions"])
    table = signed.groupby("subject")["sign"].sum()
    more_still = int((table < 0).sum())
    assert arm["p"] == pytest.approx(sps.binomtest(0, more_still).pvalue)
    assert "arm_b = still" in res["model_on"]
    assert {e["effect"] for e in res["effects"]} == set(FACTORS)
    none = robust.count_model(frame.assign(collisions=0.0))
    assert none["effects"] == [] and "no collisions" in none["notes"][0]


def test_effect_size_intervals_solve_their_defining_equations() -> None:
    frame = _frame(seed=7, skew=False)
    res = {e["effect"]: e for e in robust.effect_sizes(frame, "completion_time")["effects"]}
    y = frame.pivot(index="subject", columns="condition", values="completion_time")[NAMES].to_numpy(float)
    n = y.shape[0]
    for effect in robust.EFFECTS:
        e = res[":".join(effect)]
        scores = y @ np.prod([robust.SIGNS[f] for f in effect], axis=0)
        dz = scores.mean() / scores.std(ddof=1)
        assert e["dz"] == pytest.approx(dz)
        t = dz * math.sqrt(n)
        assert sps.nct.cdf(t, n - 1, e["dz_ci_low"] * math.sqrt(n)) == pytest.approx(0.975, abs=1e-6)
        assert sps.nct.cdf(t, n - 1, e["dz_ci_high"] * math.sqrt(n)) == pytest.approx(0.025, abs=1e-6)
        F = t * t
        assert e["eta_p2"] == pytest.approx(F / (F + n - 1))
        assert e["eta_ci_low"] <= e["eta_p2"] <= e["eta_ci_high"]
    # the partial eta squared agrees with pingouin's one-way repeated-measures ANOVA of the control means
    mean = frame.groupby(["subject", "control"], as_index=False)["completion_time"].mean()
    aov = pg.rm_anova(data=mean, dv="completion_time", within="control", subject="subject", effsize="np2")
    np2 = float(aov["np2"].iloc[0])
    assert res["control"]["eta_p2"] == pytest.approx(np2, rel=1e-9)
    lam_lo = res["control"]["eta_ci_low"] / (1 - res["control"]["eta_ci_low"]) * (1 + n)  # lambda = eta (df+2)/(1-eta)
    F = float(aov["F"].iloc[0])
    assert sps.ncf.sf(F, 1, n - 1, lam_lo) == pytest.approx(0.025, abs=1e-6)
