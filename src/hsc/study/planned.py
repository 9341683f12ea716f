"""The analysis a study's plan declares (hsc.study.plan): the headline results of its report.

For each failed-trial rule of the plan (primary, then secondary) and each declared metric, the one
primary test; for the declared post-hoc metrics, the 28 pairs of conditions by the one declared
post-hoc test. Holm's correction is applied over each declared family (the effects of one metric,
or of the whole study; the pairs of one metric, or of the whole study), and a test is significant
when its Holm-adjusted p is below the plan's alpha. The secondary rule repeats the tests of the
metrics it changes (completion time, path) as its own families: it is reported, not confirmatory.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from hsc.study.plan import FAILED_RULE_LABELS, POSTHOC_TEST_LABELS, TEST_LABELS, AnalysisPlan
from hsc.study.report_format import number as _number
from hsc.study.robust import art_anova, count_model, holm, mixed_model, posthoc
from hsc.study.stats import METRIC_LABELS, cochran_q_success, describe, friedman_success, json_number, rm_anova


def _has_data(frame: pd.DataFrame, metric: str) -> bool:
    return not frame.empty and metric in frame and bool(frame[metric].notna().any())


def _effect_rows(metric: str, test: str, result: dict[str, Any]) -> list[dict[str, Any]]:
    """The tests of one primary analysis as rows: effect, label, statistic (text), p."""
    rows = []
    for e in result.get("effects", []):
        if test in ("art", "anova"):
            df2 = e.get("df2")
            text = f"F(1, {int(df2)}) = {_number(e.get('F'))}" if df2 is not None else "-"
        elif test == "lmm":
            text = f"chi2(1) = {_number(e.get('lr'))}; estimate {_number(e.get('estimate'))}"
        else:  # count_model
            rr = e.get("rate_ratio")
            text = f"rate ratio {_number(rr)}" + (f" [{_number(e['ci_low'])}, {_number(e['ci_high'])}]"
                                                  if e.get("ci_low") is not None else "") + f" ({e.get('test')})"
        rows.append({"metric": metric, "effect": e["effect"], "label": e["label"], "statistic": text,
                     "p": json_number(e.get("p")), "note": e.get("note")})
    return rows


def primary_test(frame: pd.DataFrame, metric: str, test: str) -> dict[str, Any]:
    """One metric's declared primary test: ``tests`` (rows of :func:`_effect_rows`), ``n_subjects``,
    ``notes`` and the full result under ``detail``."""
    out: dict[str, Any] = {"metric": metric, "label": METRIC_LABELS.get(metric, metric), "test": test,
                           "test_label": TEST_LABELS[test], "n_subjects": 0, "tests": [], "notes": []}
    if not _has_data(frame, metric):
        out["notes"].append(f"no {metric} data in this study; the declared test is not run")
        return out
    if test in ("cochran_q", "friedman"):
        res = cochran_q_success(frame) if test == "cochran_q" else friedman_success(frame)
        out["n_subjects"] = res["n"]
        symbol = "Q" if test == "cochran_q" else "chi2"
        out["tests"].append({"metric": metric, "effect": "condition", "label": "the eight conditions",
                             "statistic": f"{symbol}({res['df']}) = {_number(res['statistic'])}",
                             "p": res["p"], "note": res.get("note")})
        if res.get("note"):
            out["notes"].append(res["note"])
        out["detail"] = res
        return out
    runner = {"art": art_anova, "anova": rm_anova, "lmm": mixed_model, "count_model": count_model}[test]
    res = runner(frame, metric)
    out["n_subjects"] = res.get("n_subjects", 0)
    out["tests"] = _effect_rows(metric, test, res)
    out["notes"] += [str(n) for n in res.get("notes", [])]
    out["detail"] = res
    return out


def _apply_holm(rows: list[dict[str, Any]], family: str, alpha: float) -> None:
    adjusted = holm([math.nan if r["p"] is None else float(r["p"]) for r in rows])
    for row, adj in zip(rows, adjusted, strict=True):
        row["family"] = family
        row["family_size"] = sum(1 for r in rows if r["p"] is not None)
        row["p_holm"] = json_number(adj)
        row["significant"] = None if row["p_holm"] is None else bool(row["p_holm"] < alpha)


def _families(groups: dict[str, list[dict[str, Any]]], scope: str, kind: str, alpha: float,
              role: str) -> list[dict[str, Any]]:
    """Holm over each family of ``groups`` (metric -> rows): one per metric, or all in one."""
    families = []
    if scope == "metric":
        for metric, rows in groups.items():
            name = f"{role}: {kind} of {metric}"
            _apply_holm(rows, name, alpha)
            families.append({"name": name, "kind": kind, "metrics": [metric], "size": len(rows),
                             "tested": sum(1 for r in rows if r["p"] is not None)})
    else:
        name = f"{role}: {kind} of every metric"
        rows = [r for group in groups.values() for r in group]
        _apply_holm(rows, name, alpha)
        families.append({"name": name, "kind": kind, "metrics": list(groups), "size": len(rows),
                         "tested": sum(1 for r in rows if r["p"] is not None)})
    return families


def planned_section(frame: pd.DataFrame, plan: AnalysisPlan, role: str) -> dict[str, Any]:
    """The declared tests of one failed-trial rule (``role``: "primary" or "secondary")."""
    rule = plan.failed_primary if role == "primary" else plan.failed_secondary
    metrics = list(plan.primary) if role == "primary" else [m for m in plan.primary if m in plan.failed_metrics]
    pairs_of = list(plan.posthoc_metrics) if role == "primary" else \
        [m for m in plan.posthoc_metrics if m in plan.failed_metrics]
    out: dict[str, Any] = {"role": role, "rule": rule, "rule_label": FAILED_RULE_LABELS[rule],
                           "metrics": {}, "posthoc": {}, "families": [], "descriptives": {}}
    for metric in metrics:
        out["metrics"][metric] = primary_test(frame, metric, plan.primary[metric])
    for metric in pairs_of:
        res = posthoc(frame, metric, plan.posthoc_test) if _has_data(frame, metric) else \
            {"metric": metric, "test": plan.posthoc_test, "pairs": [], "notes": [f"no {metric} data"]}
        res["test_label"] = POSTHOC_TEST_LABELS[plan.posthoc_test]
        out["posthoc"][metric] = res
    for metric in plan.failed_metrics:
        if _has_data(frame, metric):
            out["descriptives"][metric] = describe(frame, metric)
    out["families"] += _families({m: r["tests"] for m, r in out["metrics"].items()}, plan.effects_family,
                                 "primary tests", plan.alpha, role)
    out["families"] += _families({m: r["pairs"] for m, r in out["posthoc"].items()}, plan.posthoc_family,
                                 "post-hoc pairs", plan.alpha, role)
    return out


def planned_analysis(frames: dict[str, pd.DataFrame], plan: AnalysisPlan) -> dict[str, Any]:
    """Both rules' sections; ``frames`` maps each failed-trial rule to its study frame."""
    return {"alpha": plan.alpha, "posthoc_test": plan.posthoc_test,
            "primary": planned_section(frames[plan.failed_primary], plan, "primary"),
            "secondary": planned_section(frames[plan.failed_secondary], plan, "secondary")}
