"""The report's sections beyond the paper's ANOVA (hsc.study.report_robust) and for the
questionnaires (hsc.study.report_questionnaire), from hand-made statistics: every number is
shown where it belongs, with its significance mark. The whole report of a real study folder:
test_study_stats.py, test_study_questionnaire.py."""

from __future__ import annotations

from typing import Any

from hsc.study.report_questionnaire import PAPER_PREFERENCE, render_questionnaire
from hsc.study.report_robust import normality_caveat, render_robust


def _robust(count_model: dict[str, Any] | None = None, tie_share: float = 0.1) -> dict[str, Any]:
    return {"collisions": {
        "art": {"effects": [{"effect": "S", "F": 12.3, "p": 0.0004}], "tie_share": tie_share,
                "notes": ["aligned ranks of 16 subjects"]},
        "lmm": {"effects": [{"effect": "S", "estimate": -1.5, "ci_low": -2.25, "ci_high": -0.75, "p": 0.02}],
                "variance": {"subject": 0.125, "residual": 0.5}, "notes": ["REML converged"]},
        "effect_sizes": {"effects": [
            {"effect": "S", "label": "shared control", "eta_p2": 0.4, "eta_ci_low": 0.1, "eta_ci_high": 0.6,
             "dz": 1.2, "dz_ci_low": 0.5, "dz_ci_high": float("inf")},
            {"effect": "H", "label": "haptics", "eta_p2": 0.01, "eta_ci_low": 0.0, "eta_ci_high": 0.2,
             "dz": 0.1, "dz_ci_low": -0.4, "dz_ci_high": 0.6}]},
        "count_model": count_model}}


def test_robust_section_rows_and_notes() -> None:
    lines = render_robust({"robust": _robust()})
    text = "\n".join(lines)
    assert lines[0] == "## Beyond the paper's ANOVA (exploratory)" and "### collisions" in lines
    assert "without correction for multiplicity" in lines[2]
    assert "| shared control | 12.3, p < 0.001 *** | -1.5 [-2.25, -0.75], p 0.020 * | 0.4 [0.1, 0.6] | " \
           "1.2 [0.5, inf] |" in lines
    assert "| haptics | - | - | 0.01 [0, 0.2] | 0.1 [-0.4, 0.6] |" in lines  # no ART or LMM row for it
    assert "LMM variances: subject 0.125, residual 0.5." in lines
    assert "Note: aligned ranks of 16 subjects" in lines and "Note: REML converged" in lines
    assert "Post-hoc" not in text  # the post-hoc pairs are the plan's one declared test (report_plan)
    assert "tied" not in text and "Count model" not in text


def test_robust_section_warns_of_ties_and_shows_the_count_model() -> None:
    count = {"method": "Poisson GEE", "model_on": "collisions per trial", "notes": ["robust standard errors"],
             "effects": [{"label": "haptics", "rate_ratio": 0.5, "ci_low": 0.3, "ci_high": 0.8, "p": 0.004,
                          "test": "Wald"}]}
    lines = render_robust({"robust": _robust(count, tie_share=0.62)})
    tie = next(line for line in lines if "tied" in line)
    assert tie.startswith("Note: 62 % of the values are tied") and tie.endswith("(use the count model below).")
    assert "Count model (Poisson GEE; fitted on collisions per trial):" in lines
    assert "| haptics | 0.5 [0.3, 0.8] | 0.004 | Wald |" in lines
    assert "Note: robust standard errors" in lines
    assert render_robust({}) == [] and render_robust({"robust": None}) == []


def test_normality_caveat_counts_the_rejecting_cells_per_metric() -> None:
    stats = {"shapiro": {"completion_time": [{"normal": True}, {"normal": False}, {"normal": False},
                                             {"normal": None}],
                         "path_length": [{"normal": True}, {"normal": None}]}}
    lines = normality_caveat(stats)
    assert len(lines) == 2 and lines[-1] == ""
    assert lines[0].startswith("**completion time [s]**: normality is rejected in 2 of 3 cells")
    assert normality_caveat({"shapiro": {"path_length": [{"normal": True}]}}) == []
    assert normality_caveat({}) == []


def test_questionnaire_section_with_and_without_answers() -> None:
    none = render_questionnaire({})
    assert none[0] == "## Questionnaires" and "No questionnaire in this folder" in none[2]
    q = {"rows": 24, "subjects": 3, "tlx": True,
         "preference": {"counts": {"SHR": 2, "T": 1}, "binomial_p": 0.0123, "shared_control": 2, "n": 3,
                        "test": "exact binomial"}}
    lines = render_questionnaire({"questionnaire": q})
    assert lines[2] == ("24 rows from 3 subjects. Perceived effectiveness (bipolar 22-point scale) is panel (d) of "
                        "Fig. 5 and has its ANOVA above, as has the raw NASA-TLX.")
    assert f"| SHR | 2 | {PAPER_PREFERENCE['SHR']} |" in lines and "| T | 1 | 0 |" in lines
    assert ("A shared-control condition was chosen by 2 of 3 subjects (exact binomial: p = 0.0123); "
            "the paper: 15 of 15.") in lines
    no_tlx = render_questionnaire({"questionnaire": {**q, "tlx": False, "preference": None}})
    assert no_tlx[2].endswith("has its ANOVA above.") and not any("chosen" in line for line in no_tlx)
    assert sum(PAPER_PREFERENCE.values()) == 15  # the paper's fifteen participants
