"""The virtual user study of the paper (sec. IV): design, runner, store, statistics, report.

``run_study`` runs N simulated participants through the eight conditions (Williams-square
order) into a crash-safe study folder; ``analyze_folder`` writes report.md, stats.json and
Fig. 5-like figures; ``import_csv`` brings real participants' trials and ratings into the same
kind of folder. See docs/study.md.
"""

from __future__ import annotations

from hsc.extras import require

require("sim", "hsc.study (the virtual study runs trials)")
require("study", "hsc.study")


from pathlib import Path

from hsc.study.design import (
    CONDITION_NAMES,
    LATIN_SQUARE,
    StudyDesign,
    TrialSpec,
    condition_order,
    trial_seed,
    williams_square,
)
from hsc.study.importer import CsvImportError, ImportSummary, create_imported_folder, import_csv
from hsc.study.plan import AnalysisPlan, AnalysisPlanError, default_plan, load_plan
from hsc.study.runner import StudySummary, run_study
from hsc.study.store import StudyConfig, StudyFolderError, StudyStore

__all__ = [
    "CONDITION_NAMES", "LATIN_SQUARE", "AnalysisPlan", "AnalysisPlanError", "CsvImportError", "ImportSummary",
    "StudyConfig", "StudyDesign", "StudyFolderError", "StudyStore", "StudySummary", "TrialSpec", "analyze_folder",
    "condition_order", "create_imported_folder", "default_plan", "import_csv", "load_plan", "run_study", "trial_seed",
    "williams_square",
]


def analyze_folder(folder: str | Path, out: str | Path | None = None, *, replace_plan: str | Path | None = None,
                   plan_change_reason: str | None = None) -> dict[str, Path]:
    """Statistics, report.md, stats.json and Fig. 5 of a study folder as its analysis plan declares
    (see :mod:`hsc.study.report`, :mod:`hsc.study.plan`)."""
    from hsc.study.report import analyze_folder as _analyze  # pandas, scipy, statsmodels: loaded on use

    return _analyze(folder, out, replace_plan=replace_plan, plan_change_reason=plan_change_reason)
