"""Markdown section of report.md for the questionnaires (hsc.study.questionnaire): preference
counts next to the paper's; effectiveness and NASA-TLX are analysed like the other metrics
(descriptives, Shapiro-Wilk, ANOVA, the rank-based routes) and drawn in Fig. 5d."""

from __future__ import annotations

from typing import Any

# the paper (sec. IV-C): all fifteen chose a shared-control condition; SHR 10, SH 3, SR 2
PAPER_PREFERENCE = {"SHR": 10, "SH": 3, "SR": 2}


def render_questionnaire(stats: dict[str, Any]) -> list[str]:
    q = stats.get("questionnaire")
    if not q:
        return ["## Questionnaires", "",
                "No questionnaire in this folder (perceived effectiveness, preference and NASA-TLX come from real "
                "participants: `hsc study questionnaire DIR CSV`; simulated participants give none).", ""]
    out = ["## Questionnaires", "",
           f"{q['rows']} rows from {q['subjects']} subjects. Perceived effectiveness (bipolar 22-point scale) is "
           "panel (d) of Fig. 5 and has its ANOVA above" + (", as has the raw NASA-TLX" if q.get("tlx") else "")
           + ".", ""]
    pref = q.get("preference")
    if pref:
        out += ["Condition chosen as the most effective:", "",
                "| condition | subjects | paper (15 subjects) |", "|---|---|---|"]
        out += [f"| {name} | {count} | {PAPER_PREFERENCE.get(name, 0)} |" for name, count in pref["counts"].items()]
        p = pref["binomial_p"]
        out += ["", f"A shared-control condition was chosen by {pref['shared_control']} of {pref['n']} subjects "
                f"({pref['test']}: p = {p:.3g}); the paper: 15 of 15." if p is not None else "", ""]
    return out
