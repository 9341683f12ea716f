"""The report's headline section: the analysis plan a study follows and the tests it declares
(hsc.study.planned), under the primary and the secondary failed-trial rule."""

from __future__ import annotations

from typing import Any

from hsc.study.plan import FAILED_RULE_LABELS, PLAN_FILE, POSTHOC_TEST_LABELS
from hsc.study.report_format import number as _f
from hsc.study.report_format import p_value as _p
from hsc.study.stats import METRIC_LABELS


def _sig(row: dict[str, Any]) -> str:
    significant = row.get("significant")
    return "-" if significant is None else ("**yes**" if significant else "no")


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


def _scope(scope: str, what: str) -> str:
    return f"{what} of each metric" if scope == "metric" else f"{what} of all metrics together"


def render_plan_status(plan: dict[str, Any]) -> list[str]:
    """Which plan the analysis follows, whether it was fixed before the data, and every change."""
    sha = str(plan.get("sha256", ""))
    out = []
    if plan.get("source") == "default":
        out += [f"**Not fixed before the data.** {str(plan.get('note', '')).capitalize()} (default plan sha256 "
                f"`{sha[:16]}`).", ""]
    else:
        history = plan.get("history") or []
        first = history[0] if history else {}
        out += [f"Analysis plan `{PLAN_FILE}`, sha256 `{sha[:16]}`; the first plan was {first.get('reason', '?')} "
                f"({first.get('recorded', '?')}, {first.get('trials_done', '?')} trials done).", ""]
        if plan.get("note"):
            out += [f"**Plan changed after the data.** {str(plan['note']).capitalize()}.", ""]
        if len(history) > 1:
            out += ["Plan changes:", ""]
            out += _table(["recorded", "old sha256", "new sha256", "trials done then", "reason"],
                          [[h["recorded"], f"`{str(h.get('previous_sha256') or '-')[:16]}`", f"`{h['sha256'][:16]}`",
                            str(h["trials_done"]), h["reason"]] for h in history[1:]])
    failed = plan.get("failed_trials", {})
    families = plan.get("families", {})
    posthoc = plan.get("posthoc", {})
    out += [f"alpha = {plan.get('alpha')}; primary tests: "
            + ", ".join(f"{m} {t}" for m, t in (plan.get("primary") or {}).items())
            + f"; failed trials: primary rule {failed.get('primary')} "
            f"({FAILED_RULE_LABELS.get(failed.get('primary', ''), '?')}), secondary rule {failed.get('secondary')} "
            f"({FAILED_RULE_LABELS.get(failed.get('secondary', ''), '?')}), for "
            f"{', '.join(failed.get('metrics', []))}; "
            f"post-hoc: {POSTHOC_TEST_LABELS.get(posthoc.get('test', ''), '?')} of the 28 pairs of conditions for "
            f"{', '.join(posthoc.get('metrics', [])) or 'no metric'}; Holm over the "
            f"{_scope(families.get('effects', ''), 'primary tests')} and over the "
            f"{_scope(families.get('posthoc', ''), 'post-hoc pairs')}.", ""]
    return out


def _render_section(section: dict[str, Any]) -> list[str]:
    out = []
    for res in section["metrics"].values():
        out += [f"#### {res['label']}: {res['test_label']}", ""]
        if res["tests"]:
            family = res["tests"][0].get("family", "")
            out += [f"Subjects: {res['n_subjects']}. Holm family: {family} "
                    f"({res['tests'][0].get('family_size', '?')} with a p value).", ""]
            out += _table(["effect", "statistic", "p", "p (Holm)", "significant"],
                          [[r["label"], r["statistic"], _p(r["p"]), _p(r.get("p_holm")), _sig(r)]
                           for r in res["tests"]])
        for note in res.get("notes", []):
            out += [f"Note: {note}", ""]
    for metric, res in section["posthoc"].items():
        pairs = res.get("pairs", [])
        label = METRIC_LABELS.get(metric, metric)
        if not pairs:
            out += [f"Post-hoc ({res.get('test_label')}), {label}: not run ({'; '.join(res.get('notes', []))}).", ""]
            continue
        significant = [p for p in pairs if p.get("significant")]
        family = pairs[0].get("family", "")
        out += [f"Post-hoc ({res.get('test_label')}; Holm family: {family}, {pairs[0].get('family_size')} with a "
                f"p value), {label}: {len(significant)} of {len(pairs)} pairs significant.", ""]
        if significant:
            stat = "W" if res.get("test") == "wilcoxon" else "t"
            out += _table(["pair", "mean difference (2nd - 1st)", stat, "p", "p (Holm)", "d_z"],
                          [[f"{p['a']} vs {p['b']}", _f(p["mean_diff"]), _f(p["statistic"]), _p(p["p"]),
                            _p(p["p_holm"]), _f(p["dz"])] for p in significant])
    return out


def _both_rules_means(planned: dict[str, Any]) -> list[str]:
    primary, secondary = planned["primary"], planned["secondary"]
    metrics = [m for m in secondary.get("descriptives", {}) if m in primary.get("descriptives", {})]
    if not metrics:
        return []
    header = ["condition"]
    for m in metrics:
        header += [f"{METRIC_LABELS.get(m, m)}, {primary['rule']}", f"{METRIC_LABELS.get(m, m)}, {secondary['rule']}"]
    rows = []
    names = [r["condition"] for r in primary["descriptives"][metrics[0]]]
    for i, name in enumerate(names):
        row = [name]
        for m in metrics:
            for section in (primary, secondary):
                r = section["descriptives"][m][i]
                row.append("-" if r["mean"] is None else f"{r['mean']:.4g} (n={r['n']})")
        rows.append(row)
    return [f"Mean per condition under both rules ({primary['rule']}: {primary['rule_label']}; {secondary['rule']}: "
            f"{secondary['rule_label']}):", "", *_table(header, rows)]


def render_planned(stats: dict[str, Any]) -> list[str]:
    """The headline section of report.md (empty without a planned analysis)."""
    planned = stats.get("planned")
    if not planned:
        return []
    out = ["## Planned analysis (the headline results)", "", *render_plan_status(stats.get("plan", {}))]
    primary, secondary = planned["primary"], planned["secondary"]
    out += [f"### Primary rule: {primary['rule_label']}", ""]
    out += _render_section(primary)
    out += [f"### Secondary rule: {secondary['rule_label']}", "",
            "The same declared tests for the metrics the failed-trial rule changes, as their own Holm families; "
            "reported whatever they show, and secondary to the rule above.", ""]
    out += _render_section(secondary)
    out += _both_rules_means(planned)
    out += ["Everything below is secondary or exploratory (p values there are not corrected for multiplicity).", ""]
    return out
