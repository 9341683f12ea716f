"""`hsc tune`: a search over the parameters with Optuna, each point scored on virtual participants.

A point of the :class:`~hsc.tune.space.SearchSpace` is run as a batch of simulated trials (every
chosen subject x condition of the population, the study's trial function) on a
:class:`~hsc.study.pool.TrialPool` (local processes or Ray) and scored by the objectives of
:mod:`hsc.tune.objectives`. The first point is the base parameter set itself (the reference of
the weighted score). Several points run at once when the pool has more workers than a batch has
trials.

The Optuna study lives in ``OUT/tune.sqlite`` (an SQLite file, which Optuna's dashboard reads).
A run holds a lock on the folder; a point left running by a killed run is marked failed when the
next run starts, and the run goes on until ``n_trials`` points are complete, so re-running the
same command resumes. The folder remembers its settings and refuses other ones. At the end it
writes ``best.toml`` (a complete parameter file for ``hsc trial / study / teleop --params``),
in pareto mode also ``pareto/point-N.toml`` for each point of the front, and ``points.csv``.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hsc.errors import HscError, InvalidParameter
from hsc.extras import MissingExtra, install_hint
from hsc.operator.population import POPULATION_TRIAL_FN
from hsc.params import SystemParams
from hsc.study.design import CONDITION_NAMES, TrialSpec, condition_order
from hsc.study.pool import TrialJob, TrialPool, check_importable
from hsc.study.runner import DEFAULT_TRIAL_FN, rates_dict
from hsc.tune.objectives import DEFAULT_WEIGHTS, OBJECTIVES, check_weights, evaluate, record_of, weighted_score
from hsc.tune.space import ChoiceKnob, SearchSpace, default_space

log = logging.getLogger(__name__)

MODES = ("weighted", "pareto")
STUDY_NAME = "hsc-tune"
STORAGE_FILE = "tune.sqlite"


class TuneFolderError(HscError):
    """The folder belongs to another search, or another run holds it."""


@dataclass(frozen=True)
class TuneConfig:
    """What identifies a search (stored in its database; a resume must match)."""

    subjects: tuple[int, ...] = (0, 1, 2, 3)
    conditions: tuple[str, ...] = ("SHR", "THR")
    population: str = "expert"
    seed: int = 0
    timeout: float = 60.0  # [s] simulated, per trial
    mode: str = "weighted"
    weights: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    sampler_seed: int = 0
    trial_fn_override: str | None = None  # "module:function" instead of the population's (tests, own models)

    def __post_init__(self) -> None:
        if not self.subjects or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in self.subjects):
            raise InvalidParameter(f"subjects must be integers >= 0, got {list(self.subjects)!r}")
        unknown = [c for c in self.conditions if c not in CONDITION_NAMES]
        if not self.conditions or unknown:
            raise InvalidParameter(f"unknown conditions {unknown}; valid: {', '.join(CONDITION_NAMES)}")
        if self.population not in POPULATION_TRIAL_FN:
            raise InvalidParameter(f"unknown population {self.population!r}; valid: {', '.join(POPULATION_TRIAL_FN)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameter(f"the seed must be an integer >= 0, got {self.seed!r}")
        if isinstance(self.timeout, bool) or not isinstance(self.timeout, int | float) or \
                not (math.isfinite(self.timeout) and self.timeout > 0):
            raise InvalidParameter(f"timeout must be a finite number of seconds > 0, got {self.timeout!r}")
        if self.mode not in MODES:
            raise InvalidParameter(f"unknown mode {self.mode!r}; valid: {', '.join(MODES)}")
        object.__setattr__(self, "weights", check_weights(self.weights))

    @property
    def objectives(self) -> tuple[str, ...]:
        """The objectives in use: those with a weight > 0, in the order of OBJECTIVES."""
        return tuple(name for name in OBJECTIVES if self.weights.get(name, 0.0) > 0.0)

    @property
    def trial_fn(self) -> str:
        return self.trial_fn_override or POPULATION_TRIAL_FN[self.population] or DEFAULT_TRIAL_FN

    def to_json(self, space: SearchSpace, base: SystemParams, rates: dict[str, Any] | None = None) -> str:
        data = asdict(self)
        data["space"] = [asdict(k) for k in space.knobs]
        data["base"] = base.to_dict()
        if rates is not None:  # absent at the default rates: the folders of earlier searches still match
            data["rates"] = rates
        return json.dumps(data, sort_keys=True)


@dataclass
class TuneSummary:
    """What a call of :func:`run_tune` did and where the search stands."""

    folder: Path
    complete: int
    failed: int
    ran: int
    best_values: dict[str, float] | None
    best_file: Path | None
    pareto_files: list[Path] = field(default_factory=list)
    recovered: int = 0
    best_choices: dict[str, str] = field(default_factory=dict)  # the best point's choice knobs (autonomy level)


def _optuna() -> Any:
    try:
        import optuna
    except ImportError as exc:
        raise MissingExtra(f"hsc tune needs Optuna: {install_hint('tune')}") from exc
    return optuna


def _lock(folder: Path) -> Any:
    import fcntl

    handle = open(folder / "tune.lock", "a+")  # noqa: SIM115 (held for the whole run)
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise TuneFolderError(f"{folder}: another hsc tune run is using this folder") from None
    return handle


def _jobs(config: TuneConfig, params: SystemParams, number: int, layout: str | None,
          rates: dict[str, Any] | None) -> list[TrialJob]:
    params_dict = params.to_dict()
    jobs = []
    for subject in config.subjects:
        order = condition_order(subject)
        for condition in config.conditions:
            spec = TrialSpec(subject, condition, order.index(condition) + 1, False, config.seed)
            trial_id = number * 100_000 + subject * len(CONDITION_NAMES) + CONDITION_NAMES.index(condition)
            jobs.append(TrialJob(trial_id, spec, config.trial_fn, params_dict, rates, layout, float(config.timeout)))
    return jobs


def _is_default(rates: dict[str, Any]) -> bool:
    from hsc.sim.config import SimRates  # not at import: it loads the MuJoCo plant

    return SimRates(**rates) == SimRates()


def _open_study(optuna: Any, folder: Path, config: TuneConfig, space: SearchSpace, base: SystemParams,
                rates: dict[str, Any] | None) -> Any:
    storage = optuna.storages.RDBStorage(f"sqlite:///{(folder / STORAGE_FILE).resolve()}")
    signature = config.to_json(space, base, rates)
    directions = ["minimize"] * (1 if config.mode == "weighted" else len(config.objectives))
    names = [s.study_name for s in optuna.study.get_all_study_summaries(storage)]
    sampler = optuna.samplers.TPESampler(seed=config.sampler_seed, multivariate=True, n_startup_trials=8)
    if STUDY_NAME in names:
        study = optuna.load_study(study_name=STUDY_NAME, storage=storage, sampler=sampler)
        if study.user_attrs.get("hsc_config") != signature:
            raise TuneFolderError(f"{folder}: this folder holds a search with other settings; use another --out")
        return study
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, sampler=sampler, directions=directions)
    study.set_user_attr("hsc_config", signature)
    study.set_user_attr("objectives", list(config.objectives))
    study.enqueue_trial(space.point_of(base), user_attrs={"reference": True})
    return study


def _suggest(trial: Any, space: SearchSpace) -> dict[str, float | str]:
    """One point: a float per number knob, a word per choice knob (Optuna's categorical distribution)."""
    point: dict[str, float | str] = {}
    for k in space.knobs:
        if isinstance(k, ChoiceKnob):
            point[k.name] = str(trial.suggest_categorical(k.name, list(k.choices)))
        else:
            point[k.name] = float(trial.suggest_float(k.name, k.low, k.high, log=k.log))
    return point


def _recover(optuna: Any, study: Any) -> int:
    """Mark the points a killed run left running as failed (this run holds the folder's lock)."""
    running = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    for trial in running:
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
    return len(running)


def _reference(study: Any) -> dict[str, float] | None:
    ref = study.user_attrs.get("reference_values")
    return dict(ref) if ref else None


def run_tune(out_dir: str | Path, n_trials: int, config: TuneConfig | None = None, *,
             space: SearchSpace | None = None, base: SystemParams | None = None, executor: str = "local",
             workers: int | None = None, address: str | None = None, layout: str | Path | None = None,
             rates: Any = None) -> TuneSummary:
    """Run (or resume) a search of ``n_trials`` points in ``out_dir`` (module docstring).

    ``rates`` (a SimRates or its dict; default the trials' own, 1 kHz physics) are the loop rates of
    every trial of the search, e.g. ``SimRates.for_search()`` for 500 Hz physics; they are part of
    the folder's settings, so a resume must give the same.
    """
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise InvalidParameter(f"the number of points must be an integer >= 1, got {n_trials!r}")
    optuna = _optuna()
    config = config or TuneConfig()
    space = space or default_space()
    if base is None:
        from hsc.trial import STUDY_PARAMS

        base = STUDY_PARAMS
    check_importable(config.trial_fn, executor)
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    layout_path = None if layout is None else str(Path(layout).resolve())
    rates_json = rates_dict(rates)
    if rates_json is not None and _is_default(rates_json):
        rates_json = None  # the default rates, given explicitly: the same search
    lock = _lock(folder)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = _open_study(optuna, folder, config, space, base, rates_json)
        recovered = _recover(optuna, study)
        done_states = (optuna.trial.TrialState.COMPLETE,)
        ran = 0
        with TrialPool(executor, workers, address) as pool:
            batch_size = len(config.subjects) * len(config.conditions)
            parallel = max(1, (workers or os.cpu_count() or 1) // batch_size)
            while True:
                complete = len(study.get_trials(deepcopy=False, states=done_states))
                if complete >= n_trials:
                    break
                reference = _reference(study)
                # the reference point first and alone: the weighted score needs its values
                k = 1 if reference is None else min(parallel, n_trials - complete)
                asked = [study.ask() for _ in range(k)]
                points = {t.number: (t, _suggest(t, space)) for t in asked}
                jobs = [job for t, values in points.values()
                        for job in _jobs(config, space.apply(base, values), t.number, layout_path, rates_json)]
                records: dict[int, list[Any]] = {number: [] for number in points}
                errors: dict[int, str] = {}
                for outcome in pool.run(jobs):
                    number = outcome.trial_id // 100_000
                    if outcome.error is not None or outcome.metrics is None:
                        errors.setdefault(number, (outcome.error or "no result").strip().splitlines()[-1])
                        continue
                    records[number].append(record_of(outcome.spec.condition, outcome.spec.subject,
                                                     outcome.metrics, outcome.series, config.timeout))
                for number, (trial, _values) in points.items():
                    ran += 1
                    if number in errors:
                        trial.set_user_attr("error", errors[number])
                        study.tell(trial, state=optuna.trial.TrialState.FAIL)
                        log.warning("point %d failed: %s", number, errors[number])
                        continue
                    objective_values = evaluate(records[number], config.objectives)
                    for name, value in objective_values.items():
                        trial.set_user_attr(name, value)
                    if reference is None:
                        reference = objective_values
                        study.set_user_attr("reference_values", reference)
                    if config.mode == "weighted":
                        study.tell(trial, weighted_score(objective_values, reference,
                                                         {n: config.weights[n] for n in config.objectives}))
                    else:
                        study.tell(trial, [objective_values[n] for n in config.objectives])
                    log.info("point %d: %s", number, ", ".join(f"{n} {v:.4g}" for n, v in objective_values.items()))
        return _finish(optuna, study, folder, config, space, base, ran, recovered, rates_json)
    finally:
        lock.close()


def _finish(optuna: Any, study: Any, folder: Path, config: TuneConfig, space: SearchSpace, base: SystemParams,
            ran: int, recovered: int, rates: dict[str, Any] | None) -> TuneSummary:
    states = optuna.trial.TrialState
    complete = study.get_trials(deepcopy=False, states=(states.COMPLETE,))
    failed = study.get_trials(deepcopy=False, states=(states.FAIL,))
    frame = study.trials_dataframe()
    frame.to_csv(folder / "points.csv", index=False)
    if not complete:
        return TuneSummary(folder, 0, len(failed), ran, None, None, [], recovered)
    reference = _reference(study) or {}
    weights = {n: config.weights[n] for n in config.objectives}

    def score(trial: Any) -> float:
        return weighted_score({n: trial.user_attrs[n] for n in config.objectives}, reference, weights)

    pareto_files: list[Path] = []
    if config.mode == "pareto":
        front = sorted(study.best_trials, key=lambda t: t.number)
        (folder / "pareto").mkdir(exist_ok=True)
        for trial in front:
            path = folder / "pareto" / f"point-{trial.number}.toml"
            _write_params(path, space.apply(base, trial.params), trial, config, rates)
            pareto_files.append(path)
        best = min(front, key=score)
    else:
        best = study.best_trial
    best_file = folder / "best.toml"
    _write_params(best_file, space.apply(base, best.params), best, config, rates)
    values = {n: float(best.user_attrs[n]) for n in config.objectives}
    choices = {k.name: str(best.params[k.name]) for k in space.knobs if isinstance(k, ChoiceKnob)}
    return TuneSummary(folder, len(complete), len(failed), ran, values, best_file, pareto_files, recovered, choices)


def _write_params(path: Path, params: SystemParams, trial: Any, config: TuneConfig,
                  rates: dict[str, Any] | None) -> None:
    lines = [f"# Parameter set found by hsc tune (point {trial.number}; population {config.population}, "
             f"subjects {list(config.subjects)}, conditions {list(config.conditions)}, seed {config.seed})."]
    if rates is not None:
        lines.append(f"# Scored with physics at {rates['physics_hz']:g} Hz (the scores below are at that rate).")
    lines += [f"# {n} = {trial.user_attrs[n]:.6g}" for n in config.objectives]
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text("\n".join(lines) + "\n\n" + params.to_toml())
    os.replace(tmp, path)


def parse_weights(text: str) -> dict[str, float]:
    """``"completion_time=1,collisions=2"`` -> {name: weight} (for the command line)."""
    out: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, value = item.partition("=")
        if not sep:
            raise InvalidParameter(f"weights are NAME=VALUE pairs, got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise InvalidParameter(f"the weight of {name.strip()} must be a number, got {value!r}") from None
    return check_weights(out)


def subjects_from(spec: str | Sequence[int]) -> tuple[int, ...]:
    """``"0-3"``, ``"0,2,5"`` or a sequence -> a tuple of subject numbers."""
    if not isinstance(spec, str):
        return tuple(int(s) for s in spec)
    out: list[int] = []
    try:
        for part in filter(None, (p.strip() for p in spec.split(","))):
            lo, sep, hi = part.partition("-")
            out.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    except ValueError:
        raise InvalidParameter(f"subjects are numbers or ranges like 0-3, got {spec!r}") from None
    return tuple(out)
