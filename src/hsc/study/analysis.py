"""The whole analysis of a study: the statistics of :mod:`hsc.study.stats` and the robust checks
of :mod:`hsc.study.robust` on one study frame, and the same for a study folder (with its
questionnaire). Apart from both so that neither imports the other's caller."""

from __future__ import annotations

from typing import Any

import pandas as pd

from hsc.study.autonomy_stats import autonomy_analysis, paper_cells, reference_level
from hsc.study.plan import AnalysisPlan, default_plan
from hsc.study.planned import planned_analysis
from hsc.study.robust import robust_analysis
from hsc.study.stats import (
    ALPHA,
    ANOVA_METRICS,
    cochran_q_success,
    describe,
    friedman_success,
    ordered_conditions,
    rm_anova,
    shapiro_per_condition,
    study_frame,
    success_summary,
)


def analyze_frame(frame: pd.DataFrame) -> dict[str, Any]:
    """All statistics of a study frame (see the module docstring and :func:`study_frame`)."""
    has_ratings = "effectiveness" in frame and frame["effectiveness"].notna().any()
    metrics = [m for m in (*ANOVA_METRICS, "effectiveness", "tlx_raw") if m in frame and frame[m].notna().any()]
    described = list(dict.fromkeys([*metrics, *[m for m in ("min_distance", "peak_force", "mean_force",
                                                             "mean_speed_b", "duration") if m in frame]]))
    out: dict[str, Any] = {
        "n_subjects": int(frame["subject"].nunique()) if not frame.empty else 0,
        "n_trials": int(frame["success"].notna().sum()) if "success" in frame else 0,
        "conditions": ordered_conditions(frame),
        "alpha": ALPHA,
        "has_ratings": bool(has_ratings),
        "notes": [],
    }
    if "success" in frame:
        out["success"] = success_summary(frame)
        out["friedman"] = friedman_success(frame)
        out["cochran_q"] = cochran_q_success(frame)
    out["descriptives"] = {m: describe(frame, m) for m in described}
    out["shapiro"] = {m: shapiro_per_condition(frame, m) for m in metrics}
    out["anova"] = {m: rm_anova(frame, m) for m in metrics}
    out["robust"] = robust_analysis(frame, metrics)
    if not has_ratings:
        out["notes"].append("no perceived-effectiveness ratings in this study (simulated participants give none; "
                            "import them with `hsc study import`)")
    substituted = int(frame["completion_substituted"].sum()) if "completion_substituted" in frame else 0
    if substituted:
        out["notes"].append(f"{substituted} unsuccessful trial(s) enter the completion time with the time they "
                            "lasted (metric duration); the planned analysis also gives successful trials only")
    missing = [m for m in ANOVA_METRICS if m not in metrics]
    if missing:
        out["notes"].append(f"metrics without data: {', '.join(missing)}")
    return out


def store_levels(store: Any) -> tuple[str, ...]:
    """The autonomy levels a simulated study varies (() for one level, and for imported studies)."""
    return store.stored_config().autonomy_levels if store.kind == "simulated" else ()


def store_frame(store: Any, failed_time: str = "duration", all_levels: bool = False,
                failed_metrics: tuple[str, ...] = ("completion_time",)) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """The study frame of a :class:`~hsc.study.store.StudyStore` with its questionnaire
    (``questionnaire.csv``, hsc.study.questionnaire): effectiveness joins the ratings and the raw
    NASA-TLX becomes column ``tlx_raw``. In a study of several autonomy levels, the paper's eight
    cells per subject (:func:`hsc.study.autonomy_stats.paper_cells`) unless ``all_levels``.
    Returns (frame, questionnaire or None)."""
    from hsc.study.questionnaire import load_questionnaire

    questionnaire = load_questionnaire(store.folder, {r["label"]: r["subject"] for r in store.subjects()})
    ratings = list(store.ratings())
    if questionnaire is not None:
        ratings += [{"subject": int(s), "condition": c, "effectiveness": float(e)} for s, c, e in
                    zip(questionnaire["subject"], questionnaire["condition"], questionnaire["effectiveness"],
                        strict=True)]
    frame = study_frame(store.trials(), ratings, failed_time=failed_time, failed_metrics=failed_metrics)
    if questionnaire is not None and "tlx_raw" in questionnaire:
        frame = frame.merge(questionnaire[["subject", "condition", "tlx_raw"]], on=["subject", "condition"],
                            how="left")
    return (frame if all_levels else paper_cells(frame, store_levels(store))), questionnaire


def plan_of_store(store: Any) -> tuple[AnalysisPlan, dict[str, Any]]:
    """The plan a folder is analysed by and what the report says about it: the folder's recorded
    plan, or for a folder made before plans existed the default one (not fixed before the data)."""
    history = store.plan_history()
    plan = store.folder_plan()
    if plan is None:
        plan = default_plan()
        info = {"source": "default", "fixed_before_data": False, "history": [],
                "note": "this folder was made before analysis plans existed: it is analysed by the default plan "
                        "shipped with hsc, which was not fixed before the data"}
    else:
        changed_late = [h for h in history[1:] if h["trials_done"] > 0]
        info = {"source": "folder", "fixed_before_data": not changed_late,
                "history": [{k: h[k] for k in ("recorded", "sha256", "previous_sha256", "trials_done", "reason")}
                            for h in history], "note": None}
        if changed_late:
            last = changed_late[-1]
            info["note"] = (f"the plan was changed after {last['trials_done']} trials were done ({last['recorded']}: "
                            f"{last['reason']}); its results are not those of a plan fixed before the data")
    info.update(plan.summary())
    return plan, info


def analyze_store(store: Any) -> dict[str, Any]:
    """:func:`analyze_frame` of a :class:`~hsc.study.store.StudyStore` (with its questionnaire) under the
    primary failed-trial rule of the folder's analysis plan, the plan's declared tests under both rules
    (``planned``, hsc.study.planned), and the study's identity."""
    plan, plan_info = plan_of_store(store)
    rules = {rule: store_frame(store, rule, failed_metrics=plan.failed_metrics)
             for rule in (plan.failed_primary, plan.failed_secondary)}
    failed_time = plan.failed_primary
    frame, questionnaire = rules[failed_time]
    result = analyze_frame(frame)
    result["plan"] = plan_info
    result["planned"] = planned_analysis({rule: f for rule, (f, _) in rules.items()}, plan)
    levels = store_levels(store)
    if len(levels) > 1:
        result["autonomy"] = autonomy_analysis(
            store_frame(store, failed_time, all_levels=True, failed_metrics=plan.failed_metrics)[0], levels)
        result["notes"].append(f"autonomy levels {', '.join(levels)}: the sections before the autonomy section use "
                               f"the S trials at {reference_level(levels)} (and every T trial)")
    if questionnaire is not None:
        from hsc.study.questionnaire import preference_summary

        result["questionnaire"] = {"rows": len(questionnaire), "subjects": int(questionnaire["subject"].nunique()),
                                   "tlx": "tlx_raw" in questionnaire}
        if "preferred" in questionnaire:
            result["questionnaire"]["preference"] = preference_summary(questionnaire)
    result["failed_time"] = failed_time
    info = store.info
    counts = store.counts()
    keys = ("kind", "created", "package_version", "study_seed", "seed_scheme", "subjects", "practice", "timeout",
            "param_hash", "layout", "trial_fn")
    result["study"] = {k: info[k] for k in keys}
    result["study"]["autonomy_levels"] = list(levels)
    result["study"]["trials"] = counts
    return result
