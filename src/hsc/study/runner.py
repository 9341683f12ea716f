"""Running a virtual user study: every planned trial of the design (paper sec. IV-A/IV-B) through
a trial function, in parallel, streamed into the study folder as trials finish.

Executors: ``"local"`` (default) a ``ProcessPoolExecutor`` with one worker per core; ``"ray"``
the same trials as Ray tasks on a local or remote cluster; ``"serial"`` everything in this
process (debugging, closures as trial functions). Workers only compute: they return metrics and
the series as Parquet bytes, and this process alone writes the folder (hsc.study.store), so a run can
be killed at any moment and re-running the same command resumes it.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hsc.errors import InvalidParameter
from hsc.params import SystemParams
from hsc.study.design import StudyDesign, TrialSpec, check_autonomy_levels
from hsc.study.plan import AnalysisPlan, resolve_plan
from hsc.study.pool import (
    EXECUTORS,
    StudyInterrupted,
    TrialFn,
    TrialJob,
    TrialOutcome,
    TrialPool,
    check_importable,
    execute_trial,
    function_path,
    resolve_trial_fn,
    series_to_parquet,
)
from hsc.study.store import StudyConfig, StudyStore
from hsc.validation import positive_number

DEFAULT_TRIAL_FN = "hsc.trial:run_trial"
# what this module offers from the pool, for callers of the runner
__all__ = ["DEFAULT_TRIAL_FN", "EXECUTORS", "StudyInterrupted", "StudySummary", "TrialJob", "TrialOutcome",
           "execute_trial", "function_path", "resolve_trial_fn", "run_study", "series_to_parquet", "study_config"]


@dataclass
class StudySummary:
    """What a call of :func:`run_study` did and where the study stands."""

    folder: Path
    total: int
    done: int
    failed: int
    ran: int
    already_done: int
    wall_time: float
    executor: str
    workers: int
    recovered: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return self.done == self.total


# --------------------------------------------------------------------------- progress


class _Progress:
    """A tqdm bar on stderr (tqdm comes with the [study] extra); nothing when disabled."""

    def __init__(self, total: int, initial: int, enabled: bool, desc: str) -> None:
        self.total, self.count, self.enabled, self.desc = total, initial, enabled, desc
        self.failed = 0
        self._bar: Any = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, desc=desc, unit="trial", file=sys.stderr,
                             dynamic_ncols=True, smoothing=0.05)

    def update(self, failed: bool) -> None:
        self.count += 1
        self.failed += int(failed)
        if self._bar is not None:
            if failed:
                self._bar.set_postfix(failed=self.failed, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


# --------------------------------------------------------------------------- the study


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def rates_dict(rates: Any) -> dict[str, Any] | None:
    if rates is None:
        return None
    if isinstance(rates, dict):
        from hsc.sim.config import SimRates

        rates = SimRates(**rates)  # validates
    data = asdict(rates)
    if not data.get("allow_coarse_physics", False):
        # the opt-in is recorded only when used, so folders made before it existed still resume
        data.pop("allow_coarse_physics", None)
    return data


# planned trials a study may have unless asked for more: 12,500 subjects, far beyond any real study,
# and still a creation of seconds (10 M subjects would plan 80 M rows in one transaction)
MAX_PLANNED_TRIALS = 100_000


def study_levels(params: SystemParams, autonomy: str | tuple[str, ...] | list[str] | None
                 ) -> tuple[SystemParams, tuple[str, ...]]:
    """(parameters, design levels) of ``autonomy``: None keeps the parameters' level (the paper's
    study); one level is written into the parameters (the study is then the paper's design at that
    level); several give the design's levels, each S trial overriding the parameters' level."""
    if autonomy is None:
        return params, ()
    levels = check_autonomy_levels(autonomy.split(",") if isinstance(autonomy, str) else autonomy)
    if len(levels) == 1:
        return params.with_overrides({"control.autonomy": levels[0]}), ()
    return params, levels


def trial_params(params_dict: dict[str, Any], spec: TrialSpec) -> dict[str, Any]:
    """The parameters one trial runs with: the study's, at the trial's autonomy level if it has one."""
    if not spec.autonomy:
        return params_dict
    return SystemParams.from_dict(params_dict).with_overrides({"control.autonomy": spec.autonomy}).to_dict()


def study_config(subjects: int, *, seed: int = 0, params: SystemParams | str | Path | None = None,
                 practice: bool = False, timeout: float = 120.0, layout: str | Path | None = None,
                 rates: Any = None, trial_fn: str | TrialFn | None = None,
                 seed_scheme: str = "population", max_trials: int = MAX_PLANNED_TRIALS,
                 autonomy: str | tuple[str, ...] | list[str] | None = None) -> StudyConfig:
    """The :class:`StudyConfig` a study folder is identified by (InvalidParameter beyond ``max_trials``);
    ``autonomy``: see :func:`study_levels`."""
    from hsc._version import __version__
    from hsc.layout import PAPER_LAYOUT

    if params is None or isinstance(params, str | Path):  # a set's name or a file; None: the set "study"
        from hsc.param_sets import resolve_params

        params = resolve_params(params)[0]
    if not isinstance(params, SystemParams):
        raise InvalidParameter(f"params must be a SystemParams or a TOML path, got {type(params).__name__}")
    params, levels = study_levels(params, autonomy)
    positive_number(timeout, "timeout", unit="s")
    toml = params.to_toml()
    layout_path = Path(layout).resolve() if layout is not None else PAPER_LAYOUT
    if not layout_path.is_file():
        raise InvalidParameter(f"layout file not found: {layout_path}")
    rates_plain = rates_dict(rates)
    design = StudyDesign(subjects, seed, practice, seed_scheme, levels)  # validates
    planned = design.subjects * (design.trials_per_subject + (1 if practice else 0))
    if planned > max_trials:
        raise InvalidParameter(f"{subjects} subjects plan {planned} trials; a study has at most {max_trials} trials "
                               "unless asked for more (max_trials=, hsc study --max-trials N)")
    return StudyConfig(
        subjects=subjects, seed=seed, seed_scheme=seed_scheme, practice=bool(practice), timeout=float(timeout),
        params_toml=toml,
        param_hash=hashlib.sha256(toml.encode()).hexdigest(), layout=str(layout) if layout is not None else "paper",
        layout_hash=_file_hash(layout_path), rates_json=json.dumps(rates_plain, sort_keys=True),
        trial_fn=function_path(trial_fn or DEFAULT_TRIAL_FN), package_version=__version__, autonomy_levels=levels)


def _check_study_layout(layout: str | Path | None, params: Any) -> None:
    """What every trial needs of the layout, checked once at start-up (LayoutError), not in each trial."""
    from hsc.layout import check_trial_layout
    from hsc.system import paper_system

    system = paper_system(params=params if isinstance(params, SystemParams) else None, layout=layout)
    assert system.layout is not None
    check_trial_layout(system.layout, system.arm_a.dof, system.arm_b.dof)


def run_study(out_dir: str | Path, subjects: int, *, seed: int = 0, params: SystemParams | str | Path | None = None,
              practice: bool = False, executor: str = "local", workers: int | None = None,
              address: str | None = None, trial_fn: str | TrialFn | None = None, timeout: float = 120.0,
              layout: str | Path | None = None, rates: Any = None, seed_scheme: str = "population",
              progress: bool = True, max_trials: int = MAX_PLANNED_TRIALS,
              autonomy: str | tuple[str, ...] | list[str] | None = None,
              plan: AnalysisPlan | str | Path | None = None) -> StudySummary:
    """Run (or resume) the virtual study in ``out_dir``; returns a :class:`StudySummary`.

    ``subjects`` simulated participants do the eight conditions in Williams-square order
    (design.py), each trial with the seed given by ``seed_scheme`` (default: the study seed, as
    ``run_trial`` expects; see design.py). ``trial_fn`` (default ``hsc.trial.run_trial``, a
    callable or ``"module:function"``) is called as
    ``trial_fn(condition, subject=, seed=, system=, params=, rates=, timeout=)`` and must
    return an object with ``metrics`` (dict) and ``series`` (dict of arrays). Trials already
    done in the folder are not redone; a folder made with other settings is refused
    (:class:`~hsc.study.store.StudyFolderError`). ``executor``: ``"local"`` (processes,
    ``workers`` default ``os.cpu_count()``), ``"ray"`` (``address`` of a cluster, or a local
    one) or ``"serial"`` (this process). ``autonomy``: None (the parameters' level, the paper's
    study), one level, or several: each S condition once per level, each T condition once
    (:func:`study_levels`, design.py). ``plan``: the analysis plan a new folder fixes (an
    :class:`~hsc.study.plan.AnalysisPlan` or a TOML file; default: the shipped plan); given for an
    existing folder, it must be the folder's once a trial is done (hsc.study.plan).
    """
    TrialPool(executor, workers)  # validates both
    fixed_plan = resolve_plan(plan) if plan is not None else None
    trial_fn = trial_fn or DEFAULT_TRIAL_FN
    check_importable(trial_fn, executor)
    config = study_config(subjects, seed=seed, params=params, practice=practice, timeout=timeout, layout=layout,
                          rates=rates, trial_fn=trial_fn, seed_scheme=seed_scheme, max_trials=max_trials,
                          autonomy=autonomy)
    _check_study_layout(layout, params)
    t_start = time.perf_counter()
    with StudyStore.create_simulated(out_dir, config, fixed_plan) as store:
        store.lock()
        recovered = store.recover()
        pending = store.pending()
        counts = store.counts()
        n_workers = max(1, min(workers or os.cpu_count() or 1, max(len(pending), 1)))
        params_dict = SystemParams.from_dict(_toml_dict(config.params_toml)).to_dict()  # what the folder records
        rates_stored = json.loads(config.rates_json)
        layout_path = None if layout is None else str(Path(layout).resolve())
        jobs = [TrialJob(trial_id, spec, trial_fn, trial_params(params_dict, spec), rates_stored, layout_path,
                         config.timeout) for trial_id, spec in pending]
        run_id = store.start_run(executor, n_workers)
        bar = _Progress(counts["total"], counts["done"], progress and bool(jobs), f"study {Path(out_dir).name}")
        ran = failed = 0
        failures: list[str] = []
        # Ray counts CPUs of its own cluster (workers=None: all); the local pool gets n_workers processes
        pool = TrialPool(executor, workers if executor == "ray" else n_workers, address)
        outcomes = pool.run(jobs)
        try:
            for outcome in outcomes:
                ran += 1
                if outcome.error is None and outcome.metrics is not None:
                    store.record_done(outcome.trial_id, outcome.metrics, started=outcome.started,
                                      finished=outcome.finished, wall_time=outcome.wall_time,
                                      series=outcome.series, series_name=outcome.spec.series_name)
                    bar.update(failed=False)
                else:
                    failed += 1
                    store.record_failed(outcome.trial_id, outcome.error or "no result", started=outcome.started,
                                        finished=outcome.finished)
                    last = (outcome.error or "").strip().splitlines()
                    failures.append(f"{outcome.spec.label}: {last[-1] if last else 'no result'}")
                    bar.update(failed=True)
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()
            pool.close(wait=False)
            bar.close()
            store.finish_run(run_id, ran - failed, failed, time.perf_counter() - t_start)
        counts = store.counts()
    return StudySummary(folder=Path(out_dir), total=counts["total"], done=counts["done"], failed=counts["failed"],
                        ran=ran, already_done=counts["done"] - (ran - failed), wall_time=time.perf_counter() - t_start,
                        executor=executor, workers=n_workers, recovered=recovered, failures=failures)


def _toml_dict(text: str) -> dict[str, Any]:
    import tomllib

    return tomllib.loads(text)
