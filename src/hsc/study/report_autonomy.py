"""The autonomy section of report.md: the levels compared within each S condition
(:mod:`hsc.study.autonomy_stats`)."""

from __future__ import annotations

from typing import Any

from hsc.study.autonomy_stats import DESCRIBED_METRICS
from hsc.study.report_robust import _f, _p, _table
from hsc.study.stats import METRIC_LABELS, significance_mark


def _mean_sd(cell: dict[str, Any]) -> str:
    if cell["mean"] is None:
        return "-"
    return f"{cell['mean']:.4g}" + (f" +- {cell['sd']:.3g}" if cell["sd"] is not None else "")


def render_autonomy(stats: dict[str, Any]) -> list[str]:
    """The section's Markdown lines ([] for a study of one level)."""
    section = stats.get("autonomy")
    if not section:
        return []
    reference = section["reference"]
    out = ["## Autonomy levels", "",
           f"Levels {', '.join(section['levels'])}; each S condition was run once per level, each T condition once "
           f"(the controller runs the near-object law only under shared control). Reference: {reference} (the "
           "sections above use its S trials). Per S condition: mean +- SD per level; a one-way repeated-measures "
           f"ANOVA over the levels (AnovaRM); each level against {reference} paired by subject (level - "
           f"{reference}, 95 % t interval, paired t and Wilcoxon signed-rank p, Holm-corrected within the condition "
           "and metric).", ""]
    for entry in section["conditions"]:
        out += [f"### {entry['condition']}", ""]
        out += _table(["level", "n", "successes", *[METRIC_LABELS.get(m, m) for m in DESCRIBED_METRICS]],
                      [[row["level"], str(row["n"]), "-" if row["successes"] is None else str(row["successes"]),
                        *[_mean_sd(row[m]) for m in DESCRIBED_METRICS]] for row in entry["levels"]])
        anova_rows, pair_rows = [], []
        for metric, test in entry["tests"].items():
            a = test["anova"]
            df = f"F({int(a['df1'])}, {int(a['df2'])})"
            anova_rows.append([METRIC_LABELS.get(metric, metric), str(a["n_subjects"]),
                               f"{df} = {_f(a['F'])}", _p(a["p"]), _f(a["eta_p2"]), significance_mark(a["p"]),
                               a.get("note") or ""])
            for c in test["comparisons"]:
                interval = "-" if c["ci_low"] is None else f"{c['mean_difference']:+.4g} [{c['ci_low']:+.4g}, " \
                    f"{c['ci_high']:+.4g}]"
                pair_rows.append([METRIC_LABELS.get(metric, metric), f"{c['level']} - {c['reference']}", str(c["n"]),
                                  interval, _p(c["p_t_holm"]), _p(c["p_wilcoxon_holm"]),
                                  significance_mark(c["p_t_holm"]), c.get("note") or ""])
        out += _table(["metric", "subjects", "F", "p", "eta_p^2", "sig.", "note"], anova_rows)
        out += _table(["metric", "difference", "n", "mean [95 % CI]", "p (t, Holm)", "p (Wilcoxon, Holm)", "sig. (t)",
                       "note"], pair_rows)
    return out
