"""Markdown sections of report.md for the statistics of :mod:`hsc.study.robust` and the
questionnaires (:mod:`hsc.study.questionnaire`)."""

from __future__ import annotations

from typing import Any

from hsc.study.report_format import number as _f
from hsc.study.report_format import p_value as _p
from hsc.study.stats import METRIC_LABELS, significance_mark


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


def normality_caveat(stats: dict[str, Any]) -> list[str]:
    """One line per metric whose Shapiro-Wilk tests reject normality in some cell."""
    out = []
    for metric, rows in stats.get("shapiro", {}).items():
        tested = [r for r in rows if r.get("normal") is not None]
        failed = [r for r in tested if not r["normal"]]
        if failed:
            out.append(f"**{METRIC_LABELS.get(metric, metric)}**: normality is rejected in {len(failed)} of "
                       f"{len(tested)} cells, so its F tests are a comparison with the paper's analysis, not a "
                       "valid parametric test; the rank-based (ART) and mixed-model results below do not assume "
                       "normal cells.")
    return out + [""] if out else []


def render_robust(stats: dict[str, Any]) -> list[str]:
    robust = stats.get("robust") or {}
    if not robust:
        return []
    out = ["## Beyond the paper's ANOVA (exploratory)", "",
           "Every route for every metric, without correction for multiplicity (the declared primary tests, "
           "Holm-corrected, are in the planned analysis above). Aligned-rank-transform ANOVA (Wobbrock et al. 2011) "
           "for the 2x2x2 within design; linear mixed model with a random intercept per subject (estimate = second "
           "level minus first, interactions a difference of differences, with its Wald 95 % interval from the REML "
           "fit; p from the likelihood-ratio test of the ML fits with and without the term); effect sizes with 95 % "
           "intervals (partial eta^2 from the noncentral F, Cohen's d_z of the per-subject contrast from the "
           "noncentral t); for collisions a Poisson GEE with the subject as cluster.", ""]
    for metric, res in robust.items():
        out += [f"### {METRIC_LABELS.get(metric, metric)}", ""]
        art = {e["effect"]: e for e in res["art"]["effects"]}
        lmm = {e["effect"]: e for e in res["lmm"]["effects"]}
        es = {e["effect"]: e for e in res["effect_sizes"]["effects"]}
        rows = []
        for name, e in es.items():
            a, m = art.get(name, {}), lmm.get(name, {})
            rows.append([e["label"],
                         f"{_f(a.get('F'))}, p {_p(a.get('p'))} {significance_mark(a.get('p'))}" if a else "-",
                         f"{_f(m.get('estimate'))} [{_f(m.get('ci_low'))}, {_f(m.get('ci_high'))}], p "
                         f"{_p(m.get('p'))} {significance_mark(m.get('p'))}" if m else "-",
                         f"{_f(e['eta_p2'])} [{_f(e['eta_ci_low'])}, {_f(e['eta_ci_high'])}]",
                         f"{_f(e['dz'])} [{_f(e['dz_ci_low'])}, {_f(e['dz_ci_high'])}]"])
        out += _table(["effect", "ART F(1, n-1), p", "LMM estimate [95 % CI], LR p", "eta_p^2 [95 % CI]",
                       "d_z [95 % CI]"], rows)
        ties = res["art"].get("tie_share")
        if ties is not None and ties > 0.5:
            out += [f"Note: {100 * ties:.0f} % of the values are tied at one value: the ranks of the aligned values "
                    "are then dominated by the ties and the ART F values are not a meaningful test"
                    + (" (use the count model below)" if res.get("count_model") else "") + ".", ""]
        var = res["lmm"].get("variance") or {}
        if var:
            out += [f"LMM variances: subject {_f(var.get('subject'))}, residual {_f(var.get('residual'))}.", ""]
        for note in res["art"].get("notes", []) + res["lmm"].get("notes", []):
            out += [f"Note: {note}", ""]
        count = res.get("count_model")
        if count:
            out += [f"Count model ({count['method']}; fitted on {count['model_on']}):", ""]
            out += _table(["factor", "rate ratio (2nd / 1st level) [95 % CI]", "p", "test"],
                          [[e["label"], f"{_f(e['rate_ratio'])} [{_f(e['ci_low'])}, {_f(e['ci_high'])}]",
                            _p(e["p"]), e["test"]] for e in count["effects"]])
            for note in count.get("notes", []):
                out += [f"Note: {note}", ""]
    return out
