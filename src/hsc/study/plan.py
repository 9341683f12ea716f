"""The analysis plan of a study, fixed before the data (docs/study.md, "The analysis plan").

A plan is a small TOML file: the primary metrics with one primary test each, the rule for failed
trials (primary and secondary), the one post-hoc test, the Holm families and alpha. The default
plan ships in the package (``hsc/data/analysis_plan.toml``); ``hsc study --plan FILE`` gives
another when a folder is created. The folder keeps the file (``analysis-plan.toml``) and its
database records the text and its sha256, with every later change (hsc.study.store).

:func:`parse_plan` checks a plan completely and raises :class:`AnalysisPlanError` (one line) on
the first problem: malformed TOML, an unknown key, metric or test, a test that does not fit the
metric, a bad alpha.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hsc.errors import HscError
from hsc.file_input import read_text_input

PLAN_FILE = "analysis-plan.toml"
PLAN_VERSION = 1
DEFAULT_PLAN_PATH = Path(__file__).resolve().parents[1] / "data" / "analysis_plan.toml"

FAILED_RULES = ("duration", "exclude")
"""``duration``: a failed trial enters with the time it lasted (at most the timeout) and the path
it made; ``exclude``: successful trials only (hsc.study.stats.study_frame)."""
FAILED_RULE_LABELS = {"duration": "failed trials counted with the time they lasted (at most the timeout)",
                      "exclude": "successful trials only"}

CONTINUOUS_TESTS = ("art", "anova", "lmm")
METRIC_TESTS: dict[str, tuple[str, ...]] = {
    "completion_time": CONTINUOUS_TESTS, "path_length": CONTINUOUS_TESTS,
    "collisions": ("count_model", *CONTINUOUS_TESTS), "success": ("cochran_q", "friedman"),
    "effectiveness": CONTINUOUS_TESTS, "tlx_raw": CONTINUOUS_TESTS, "peak_force": CONTINUOUS_TESTS,
    "mean_force": CONTINUOUS_TESTS, "min_distance": CONTINUOUS_TESTS, "mean_speed_b": CONTINUOUS_TESTS,
}
"""The metrics a plan may name and the primary tests each admits."""
TEST_LABELS = {"art": "aligned-rank-transform ANOVA", "anova": "repeated-measures ANOVA (parametric)",
               "lmm": "linear mixed model, likelihood-ratio tests", "count_model": "Poisson GEE count model",
               "cochran_q": "Cochran's Q", "friedman": "Friedman test"}
FAILED_METRICS = ("completion_time", "path_length")
"""The metrics the failed-trial rule can apply to (a failed trial's collisions are counted as they are)."""
POSTHOC_TEST_LABELS = {"wilcoxon": "Wilcoxon signed-rank", "t": "paired t-test"}
FAMILY_SCOPES = ("metric", "study")

_KEYS = {"plan_version", "alpha", "failed_trials", "primary", "posthoc", "families", "description"}


class AnalysisPlanError(HscError, ValueError):
    """An analysis plan file is malformed, or a plan change is refused."""


@dataclass(frozen=True)
class AnalysisPlan:
    """A checked analysis plan and the exact text it was read from (its sha256 identifies it)."""

    text: str
    alpha: float
    primary: dict[str, str]  # metric -> primary test, in the file's order
    failed_primary: str
    failed_secondary: str
    failed_metrics: tuple[str, ...]
    posthoc_test: str
    posthoc_metrics: tuple[str, ...]
    effects_family: str
    posthoc_family: str
    description: str = ""

    @property
    def sha256(self) -> str:
        return plan_hash(self.text)

    def summary(self) -> dict[str, Any]:
        """The plan as JSON-ready data (stats.json)."""
        return {"plan_version": PLAN_VERSION, "sha256": self.sha256, "alpha": self.alpha,
                "primary": dict(self.primary),
                "failed_trials": {"primary": self.failed_primary, "secondary": self.failed_secondary,
                                  "metrics": list(self.failed_metrics)},
                "posthoc": {"test": self.posthoc_test, "metrics": list(self.posthoc_metrics)},
                "families": {"effects": self.effects_family, "posthoc": self.posthoc_family},
                "description": self.description}


def plan_hash(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _fail(where: str, message: str) -> AnalysisPlanError:
    return AnalysisPlanError(f"analysis plan {where}: {message}")


def _table(data: dict[str, Any], key: str, where: str, keys: set[str]) -> dict[str, Any]:
    value = data.get(key)
    if not isinstance(value, dict):
        raise _fail(where, f"needs a table [{key}]")
    unknown = sorted(set(value) - keys)
    if unknown:
        raise _fail(where, f"unknown key {key}.{unknown[0]} (valid: {', '.join(sorted(keys))})")
    missing = sorted(keys - set(value) - {"description"})
    if missing:
        raise _fail(where, f"[{key}] lacks {missing[0]}")
    return value


def _choice(value: Any, valid: tuple[str, ...] | list[str], name: str, where: str) -> str:
    if not isinstance(value, str) or value not in valid:
        raise _fail(where, f"{name} is {value!r}; valid: {', '.join(valid)}")
    return value


def _metric_list(value: Any, name: str, where: str, allowed: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _fail(where, f"{name} must be a list of metric names")
    for metric in value:
        if metric not in allowed:
            raise _fail(where, f"{name} names {metric!r}, which is not among {', '.join(allowed)}")
    if len(set(value)) != len(value):
        raise _fail(where, f"{name} names a metric twice")
    return tuple(value)


def parse_plan(text: str, where: str = "file") -> AnalysisPlan:
    """Check a plan's TOML text completely (module docstring); ``where`` names it in errors."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _fail(where, f"is not valid TOML ({' '.join(str(exc).split())})") from None
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise _fail(where, f"unknown key {unknown[0]!r} (valid: {', '.join(sorted(_KEYS))})")
    version = data.get("plan_version")
    if version != PLAN_VERSION or isinstance(version, bool):
        raise _fail(where, f"plan_version is {version!r}; this hsc reads plan_version = {PLAN_VERSION}")
    alpha = data.get("alpha")
    if isinstance(alpha, bool) or not isinstance(alpha, int | float) or not math.isfinite(alpha) \
            or not 0.0 < alpha < 1.0:
        raise _fail(where, f"alpha is {alpha!r}; it must be a number strictly between 0 and 1 (e.g. 0.05)")
    primary_table = data.get("primary")
    if not isinstance(primary_table, dict) or not primary_table:
        raise _fail(where, "needs a table [primary] with at least one metric = \"test\"")
    primary: dict[str, str] = {}
    for metric, test in primary_table.items():
        if metric not in METRIC_TESTS:
            raise _fail(where, f"unknown metric {metric!r} in [primary] (valid: {', '.join(METRIC_TESTS)})")
        primary[metric] = _choice(test, METRIC_TESTS[metric], f"the primary test of {metric}", where)
    failed = _table(data, "failed_trials", where, {"primary", "secondary", "metrics"})
    failed_primary = _choice(failed["primary"], FAILED_RULES, "failed_trials.primary", where)
    failed_secondary = _choice(failed["secondary"], FAILED_RULES, "failed_trials.secondary", where)
    if failed_primary == failed_secondary:
        raise _fail(where, "failed_trials.secondary must be the other rule than failed_trials.primary "
                    f"({', '.join(FAILED_RULES)})")
    failed_metrics = _metric_list(failed["metrics"], "failed_trials.metrics", where, FAILED_METRICS)
    if "completion_time" not in failed_metrics:
        raise _fail(where, "failed_trials.metrics must name completion_time (a failed trial has no completion "
                    "time of its own, so the rule always decides it)")
    posthoc = _table(data, "posthoc", where, {"test", "metrics"})
    posthoc_test = _choice(posthoc["test"], list(POSTHOC_TEST_LABELS), "posthoc.test", where)
    posthoc_metrics = _metric_list(posthoc["metrics"], "posthoc.metrics", where,
                                   [m for m in primary if m != "success"])
    families = _table(data, "families", where, {"effects", "posthoc"})
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail(where, "description must be text")
    return AnalysisPlan(text=text, alpha=float(alpha), primary=primary, failed_primary=failed_primary,
                        failed_secondary=failed_secondary, failed_metrics=failed_metrics,
                        posthoc_test=posthoc_test, posthoc_metrics=posthoc_metrics,
                        effects_family=_choice(families["effects"], FAMILY_SCOPES, "families.effects", where),
                        posthoc_family=_choice(families["posthoc"], FAMILY_SCOPES, "families.posthoc", where),
                        description=description)


def load_plan(path: str | Path) -> AnalysisPlan:
    """The checked plan in the file ``path`` (AnalysisPlanError if it cannot be read or is malformed)."""
    path = Path(path)
    text = read_text_input(path, "the analysis plan", AnalysisPlanError)
    return parse_plan(text, str(path))


def default_plan() -> AnalysisPlan:
    """The plan that ships with hsc (and that folders made before plans existed are analysed by)."""
    return parse_plan(DEFAULT_PLAN_PATH.read_text(encoding="utf-8"), "shipped with hsc")


def resolve_plan(plan: AnalysisPlan | str | Path | None) -> AnalysisPlan:
    """A plan given as a plan, a file path, or None (the default plan)."""
    if plan is None:
        return default_plan()
    if isinstance(plan, AnalysisPlan):
        return plan
    return load_plan(plan)
