"""A tuned parameter set against the base set, on virtual participants the search never saw.

Two full studies (all eight conditions, the study design of hsc.study) with the same held-out
participants: another population seed than the search used (a different draw of every subject).
Per metric the report gives both sets' means and, paired by subject (each subject's mean over
the eight conditions, both sets), the mean difference with a 95 % t interval and the Wilcoxon
signed-rank test; per set, the study's own repeated-measures ANOVA (control x arm B) as
``hsc analyze`` reports it, so one sees whether the tuned set keeps the paper's effects.
Success is compared as the number of successful trials (McNemar's exact test on the paired
trials). Each study runs at its set's autonomy level (``control.autonomy``, a search's choice knob can
change it; the report names both). Both studies run at the default loop rates, also after a search with coarser physics
(``hsc tune --physics-hz``), so the result compares with any other study. Written to
``OUT/validation/report.md`` and ``report.json``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hsc.params import SystemParams

METRICS = ("completion_time", "collisions", "path_length", "peak_force", "min_distance")


def _paired(tuned: np.ndarray, base: np.ndarray) -> dict[str, Any]:
    from scipy import stats

    diff = tuned - base
    n = int(diff.size)
    out: dict[str, Any] = {"n": n, "mean_tuned": float(tuned.mean()), "mean_base": float(base.mean()),
                           "mean_difference": float(diff.mean())}
    if n >= 2 and float(diff.std(ddof=1)) > 0.0:
        half = float(stats.t.ppf(0.975, n - 1) * diff.std(ddof=1) / math.sqrt(n))
        out["ci95"] = [out["mean_difference"] - half, out["mean_difference"] + half]
        out["wilcoxon_p"] = float(stats.wilcoxon(tuned, base, zero_method="zsplit").pvalue)
    else:
        out["ci95"] = [out["mean_difference"], out["mean_difference"]]
        out["wilcoxon_p"] = 1.0 if n >= 1 else None
    return out


def _mcnemar(tuned: np.ndarray, base: np.ndarray) -> dict[str, Any]:
    from scipy import stats

    only_tuned = int(np.sum((tuned > 0.5) & (base < 0.5)))
    only_base = int(np.sum((tuned < 0.5) & (base > 0.5)))
    discordant = only_tuned + only_base
    p = float(stats.binomtest(only_tuned, discordant, 0.5).pvalue) if discordant else 1.0
    return {"successes_tuned": int(np.sum(tuned > 0.5)), "successes_base": int(np.sum(base > 0.5)),
            "only_tuned": only_tuned, "only_base": only_base, "mcnemar_p": p}


def compare_frames(tuned: Any, base: Any) -> dict[str, Any]:
    """The paired comparison of two study frames (hsc.study.stats.study_frame) of the same subjects."""
    merged = tuned.merge(base, on=["subject", "condition"], suffixes=("_tuned", "_base"))
    out: dict[str, Any] = {"trials": int(len(merged)), "subjects": int(merged["subject"].nunique()), "metrics": {}}
    for metric in METRICS:
        a, b = f"{metric}_tuned", f"{metric}_base"
        if a not in merged or b not in merged:
            continue
        per_subject = merged.groupby("subject")[[a, b]].mean().dropna()
        out["metrics"][metric] = _paired(per_subject[a].to_numpy(float), per_subject[b].to_numpy(float))
    if "success_tuned" in merged:
        out["success"] = _mcnemar(merged["success_tuned"].to_numpy(float), merged["success_base"].to_numpy(float))
    return out


def _anova_lines(result: dict[str, Any]) -> list[str]:
    lines = []
    for metric in ("completion_time", "collisions"):
        anova = result.get("anova", {}).get(metric, {})
        effects = ", ".join(f"{e['label']} F={e['F']:.2f} p={e['p']:.3g}" if e.get("F") is not None
                            else f"{e['label']} not testable" for e in anova.get("effects", []))
        lines.append(f"- {metric}: {effects or 'not testable'}")
    return lines


def validate(out_dir: str | Path, tuned: SystemParams, base: SystemParams, *, subjects: int = 8,
             seed: int = 1000, trial_fn: str = "hsc.trial:run_trial", executor: str = "local",
             workers: int | None = None, address: str | None = None, timeout: float = 120.0,
             progress: bool = False) -> dict[str, Any]:
    """Run both studies in ``out_dir/validation/{tuned,base}`` (resumable) and write the report."""
    from hsc.study.analysis import analyze_store, store_frame
    from hsc.study.runner import run_study
    from hsc.study.store import StudyStore

    folder = Path(out_dir) / "validation"
    result: dict[str, Any] = {"subjects": subjects, "seed": seed, "trial_fn": trial_fn, "studies": {},
                              "autonomy": {"tuned": tuned.control.autonomy, "base": base.control.autonomy}}
    frames = {}
    for name, params in (("tuned", tuned), ("base", base)):
        run_study(folder / name, subjects, seed=seed, params=params, trial_fn=trial_fn, executor=executor,
                  workers=workers, address=address, timeout=timeout, progress=progress)
        with StudyStore.open(folder / name, readonly=True) as store:
            frames[name] = store_frame(store)[0]
            result["studies"][name] = analyze_store(store)
    result["comparison"] = compare_frames(frames["tuned"], frames["base"])
    (folder / "report.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    (folder / "report.md").write_text(report_markdown(result))
    return result


def report_markdown(result: dict[str, Any]) -> str:
    comparison = result["comparison"]
    lines = [f"# Tuned against base parameters: {result['subjects']} held-out subjects (seed {result['seed']}), "
             f"{comparison['trials']} paired trials", "",
             "| metric | base | tuned | tuned - base (95 % CI) | Wilcoxon p |", "|---|---|---|---|---|"]
    levels = result.get("autonomy")
    if levels:  # each study runs at its set's level (a tuned level comes from the search's autonomy knob)
        lines[1:1] = ["", f"Autonomy level: base {levels['base']}, tuned {levels['tuned']}."]
    for metric, row in comparison["metrics"].items():
        lo, hi = row["ci95"]
        p = row["wilcoxon_p"]
        lines.append(f"| {metric} | {row['mean_base']:.4g} | {row['mean_tuned']:.4g} | {row['mean_difference']:+.3g} "
                     f"({lo:+.3g}, {hi:+.3g}) | {'-' if p is None else f'{p:.3g}'} |")
    success = comparison.get("success")
    if success:
        lines += ["", f"Success: {success['successes_tuned']} (tuned) against {success['successes_base']} (base) of "
                      f"{comparison['trials']}; McNemar exact p = {success['mcnemar_p']:.3g}."]
    for name in ("base", "tuned"):
        lines += ["", f"Repeated-measures ANOVA of the {name} study (control x haptics x arm B):", *_anova_lines(
            result["studies"][name])]
    lines += ["", "Differences are per subject (mean over the eight conditions); p values are not corrected for "
              "the number of metrics."]
    return "\n".join(lines) + "\n"
