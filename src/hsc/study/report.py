"""``hsc analyze DIR``: report.md, stats.json and the Fig. 5 figures of a study folder."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from hsc.study.analysis import analyze_store, store_frame
from hsc.study.figures import FIG5_STEM, autonomy_figure, fig5
from hsc.study.report_autonomy import render_autonomy
from hsc.study.report_format import p_value as _p
from hsc.study.report_plan import render_planned
from hsc.study.report_questionnaire import render_questionnaire
from hsc.study.report_robust import normality_caveat, render_robust
from hsc.study.stats import FACTOR_LABELS, LEVELS, METRIC_LABELS, significance_mark
from hsc.study.store import StudyStore

REPORT_FILE = "report.md"
STATS_FILE = "stats.json"


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, float):
        if math.isnan(value):
            return None
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
    return value


def _atomic_text(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def _f(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "-"
    if math.isinf(value):
        return "inf"
    return f"{value:.{digits}f}"


def _g(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines + [""]


def render_report(stats: dict[str, Any], figures: list[str]) -> str:
    """The Markdown report of :func:`hsc.study.analysis.analyze_store` results."""
    study = stats.get("study", {})
    counts = study.get("trials", {})
    out = ["# User study report", ""]
    out.append("The headline results are the tests the study's analysis plan declares (next section), Holm-"
               "corrected over each declared family. The rest of the report is secondary or exploratory: the "
               "statistics as in the paper's sec. IV-C (Friedman test on success, Shapiro-Wilk per condition, "
               "three-way repeated-measures ANOVA with within-subject factors control T/S, haptics and arm B "
               "behaviour), the robust routes without correction, and Fig. 5 (mean and 95 % confidence interval per "
               "condition).")
    out.append("")
    if study:
        out += _table(["item", "value"], [
            ["kind", str(study.get("kind"))],
            ["subjects analysed", str(stats.get("n_subjects"))],
            ["trials done / total", f"{counts.get('done', '?')} / {counts.get('total', '?')}"],
            ["study seed", str(study.get("study_seed"))],
            ["seed scheme", str(study.get("seed_scheme") or "-")],
            ["hsc version", str(study.get("package_version"))],
            ["parameter hash", str(study.get("param_hash") or "-")[:16]],
            ["layout", str(study.get("layout") or "-")],
            ["trial function", str(study.get("trial_fn") or "-")],
            ["autonomy levels", ", ".join(study.get("autonomy_levels") or []) or "the parameter set's"],
            ["created", str(study.get("created"))],
        ])
        if counts and counts.get("done") != counts.get("total"):
            out += [f"**Incomplete study**: {counts.get('total', 0) - counts.get('done', 0)} trials are not done "
                    "(re-run the same `hsc study` command to finish it); the statistics use the done ones.", ""]
    for note in stats.get("notes", []):
        out += [f"Note: {note}", ""]
    out += render_planned(stats)

    if "success" in stats:
        s = stats["success"]
        out += ["## Task success (descriptive; the paper's Friedman test, secondary)", ""]
        out += _table(["condition", "n", "successes", "rate"],
                      [[r["condition"], str(r["n"]), str(r["successes"]),
                        f"{100 * r['rate']:.1f} %" if r["rate"] is not None else "-"] for r in s["per_condition"]])
        if s.get("mean_rate") is not None:
            sd = s.get("sd_rate")
            out += [f"Mean success rate across conditions: {100 * s['mean_rate']:.1f} %"
                    + (f" +- {100 * sd:.1f} % (SD of the eight rates)" if sd is not None else ""), ""]
        rows = []
        for key in ("friedman", "cochran_q"):
            t = stats.get(key)
            if t:
                rows.append([t["test"], str(t["n"]), f"{t['df']}", _f(t["statistic"]), _p(t["p"]),
                             significance_mark(t["p"]), t.get("note") or ""])
        out += _table(["test", "subjects", "df", "chi2 / Q", "p", "sig.", "note"], rows)

    desc = stats.get("descriptives", {})
    main = [m for m in ("collisions", "completion_time", "path_length", "effectiveness") if m in desc]
    for title, metrics in (("Mean and 95 % confidence interval per condition (Fig. 5)", main),
                           ("Other metrics: mean and 95 % confidence interval", [m for m in desc if m not in main])):
        if not metrics:
            continue
        out += [f"## {title}", ""]
        names = [r["condition"] for r in desc[metrics[0]]]
        rows = []
        for i, name in enumerate(names):
            row = [name]
            for m in metrics:
                r = desc[m][i]
                row.append("-" if r["mean"] is None else f"{_g(r['mean'])} [{_g(r['ci_low'])}, {_g(r['ci_high'])}]"
                           f" (n={r['n']})")
            rows.append(row)
        out += _table(["condition", *[METRIC_LABELS.get(m, m) for m in metrics]], rows)

    shapiro = stats.get("shapiro", {})
    if shapiro:
        out += ["## Shapiro-Wilk normality test per condition", "",
                "W and p per condition; `x` marks p < 0.05 (normality rejected).", ""]
        metrics = list(shapiro)
        names = [r["condition"] for r in shapiro[metrics[0]]]
        rows = []
        for i, name in enumerate(names):
            row = [name]
            for m in metrics:
                r = shapiro[m][i] if i < len(shapiro[m]) else None
                if r is None or r["W"] is None:
                    row.append(r["note"] if r else "-")
                else:
                    p_text = _p(r["p"])
                    p_text = p_text if p_text.startswith("<") else "= " + p_text
                    row.append(f"W = {r['W']:.3f}, p {p_text}" + ("" if r["normal"] else " x"))
            rows.append(row)
        out += _table(["condition", *[METRIC_LABELS.get(m, m) for m in metrics]], rows)
        failed = sum(1 for m in metrics for r in shapiro[m] if r["normal"] is False)
        tested = sum(1 for m in metrics for r in shapiro[m] if r["normal"] is not None)
        out += [f"{tested - failed} of {tested} tested cells pass (p >= 0.05).", ""]

    anova = stats.get("anova", {})
    if anova:
        out += ["## Three-way repeated-measures ANOVA (secondary: the paper's analysis, for comparison)", "",
                *normality_caveat(stats),
                "Within-subject factors control (T vs S), haptics (off vs on), arm B (still vs R); two levels "
                "each, so sphericity holds. eta_p^2 = F df1 / (F df1 + df2). "
                "Marks: * p < 0.05, ** p < 0.01, *** p < 0.001, n.s. not significant.", ""]
        for metric, res in anova.items():
            out += [f"### {res.get('label', metric)}", "", f"Subjects: {res['n_subjects']}", ""]
            if res["effects"]:
                rows = []
                for e in res["effects"]:
                    df = f"F(1, {int(e['df2'])})"
                    rows.append([e["label"], f"{df} = {_f(e['F'])}" if e["F"] is not None else f"{df} = -",
                                 _p(e["p"]), _f(e["eta_p2"]), significance_mark(e["p"]), e.get("note") or ""])
                out += _table(["effect", "F", "p", "eta_p^2", "sig.", "note"], rows)
            means = res.get("level_means", {})
            if means:
                parts = []
                for f, levels in means.items():
                    a, b = LEVELS[f]
                    parts.append(f"{FACTOR_LABELS[f]}: {a} {levels[a]:.4g}, {b} {levels[b]:.4g}")
                out += ["Level means: " + "; ".join(parts) + ".", ""]
            for note in res.get("notes", []):
                out += [f"Note: {note}", ""]

    out += render_robust(stats)
    out += render_autonomy(stats)
    out += render_questionnaire(stats)
    if figures:
        out += ["## Figures", ""]
        out += [f"![{'Completion time per autonomy level' if name.startswith('fig_autonomy') else 'Fig. 5'}]({name})"
                for name in figures if name.endswith(".png")]
        out += ["", "Also as vector files: " + ", ".join(f"`{n}`" for n in figures if n.endswith((".pdf", ".svg"))),
                ""]
    return "\n".join(out).rstrip() + "\n"


def analyze_folder(folder: str | Path, out: str | Path | None = None, *, replace_plan: str | Path | None = None,
                   plan_change_reason: str | None = None) -> dict[str, Path]:
    """Compute the statistics of a study folder as its analysis plan declares (hsc.study.plan) and
    write report.md, stats.json, fig5.pdf/svg/png (and fig_autonomy.pdf/svg/png for a study of
    several autonomy levels) (into ``out``, default the study folder). ``replace_plan``: a plan file
    that replaces the folder's first (recorded with ``plan_change_reason``, which it needs once
    trials are done). Returns the written paths by kind."""
    from hsc.study.plan import AnalysisPlanError, load_plan

    folder = Path(folder)
    if replace_plan is not None and not (plan_change_reason or "").strip():
        raise AnalysisPlanError("--replace-plan needs --plan-change-reason TEXT (the reason is recorded in the "
                                "study database and the report)")
    if replace_plan is None and plan_change_reason is not None:
        raise AnalysisPlanError("--plan-change-reason goes with --replace-plan FILE")
    new_plan = load_plan(replace_plan) if replace_plan is not None else None
    target = Path(out) if out is not None else folder
    with StudyStore.open(folder) as store:
        if new_plan is not None:
            store.replace_plan(new_plan, plan_change_reason or "", allow_change=True)
        store.check_plan_file()
        target.mkdir(parents=True, exist_ok=True)
        stats = analyze_store(store)
        stats["study"]["runs"] = store.runs()
        failed_time, failed_metrics = stats["failed_time"], tuple(stats["plan"]["failed_trials"]["metrics"])
        frame, _ = store_frame(store, failed_time, failed_metrics=failed_metrics)
        levels_frame = store_frame(store, failed_time, all_levels=True, failed_metrics=failed_metrics)[0] \
            if "autonomy" in stats else None
    figures = fig5(stats, target, frame=frame) + autonomy_figure(stats, levels_frame, target)
    written = {"stats": _atomic_text(target / STATS_FILE, json.dumps(_json_ready(stats), indent=2) + "\n")}
    written["report"] = _atomic_text(target / REPORT_FILE, render_report(stats, [p.name for p in figures]))
    for path in figures:
        kind = path.suffix.lstrip(".")
        written[kind if path.stem == FIG5_STEM else f"{path.stem.removeprefix('fig_')}_{kind}"] = path
    return written
