"""Running a virtual user study: every planned trial of the design (paper sec. IV-A/IV-B) through
a trial function, in parallel, streamed into the study folder as trials finish.

Executors: ``"local"`` (default) a ``ProcessPoolExecutor`` with one worker per core; ``"ray"``
the same trials as Ray tasks on a local or remote cluster; ``"serial"`` everything in this
process (debugging, closures as trial functions). Workers only compute: they return metrics and
the series as Parquet bytes, and this process alone writes the folder (store.py), so a run can
be killed at any moment and re-running the same command resumes it.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hsc.conditions import ALL_CONDITIONS
from hsc.errors import HscError, InvalidParameter
from hsc.extras import MissingExtra, install_hint
from hsc.params import SystemParams
from hsc.study.design import StudyDesign, TrialSpec
from hsc.study.store import StudyConfig, StudyStore, now_utc

DEFAULT_TRIAL_FN = "hsc.trial:run_trial"
EXECUTORS = ("local", "ray", "serial")
TrialFn = Callable[..., Any]


class StudyInterrupted(HscError):
    """The run stopped before every trial was done (resumable by running it again)."""


@dataclass(frozen=True)
class TrialJob:
    """Everything a worker needs for one trial (picklable, no open handles)."""

    trial_id: int
    spec: TrialSpec
    trial_fn: str | TrialFn
    params: dict[str, Any]
    rates: dict[str, Any] | None
    layout: str | None
    timeout: float


@dataclass(frozen=True)
class TrialOutcome:
    trial_id: int
    spec: TrialSpec
    metrics: dict[str, Any] | None
    series: bytes | None
    started: str
    finished: str
    wall_time: float
    error: str | None = None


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


# --------------------------------------------------------------------------- worker side

_WORKER_CACHE: dict[Any, Any] = {}


def resolve_trial_fn(trial_fn: str | TrialFn) -> TrialFn:
    """A callable from ``"package.module:function"`` (or the callable itself)."""
    if callable(trial_fn):
        return trial_fn
    module_name, sep, attr = str(trial_fn).partition(":")
    if not sep or not module_name or not attr:
        raise InvalidParameter(f"trial function must be given as 'module:function', got {trial_fn!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InvalidParameter(f"cannot import the trial function module {module_name!r}: {exc}") from exc
    obj: Any = module
    for part in attr.split("."):
        obj = getattr(obj, part, None)
    if not callable(obj):
        raise InvalidParameter(f"{trial_fn!r} is not a function")
    return obj


def function_path(trial_fn: str | TrialFn) -> str:
    """The ``module:qualname`` of a trial function (how the study folder records it)."""
    if isinstance(trial_fn, str):
        return trial_fn
    module, qualname = getattr(trial_fn, "__module__", None), getattr(trial_fn, "__qualname__", None)
    if not module or not qualname:
        raise InvalidParameter(f"cannot name the trial function {trial_fn!r}")
    return f"{module}:{qualname}"


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def series_to_parquet(series: dict[str, np.ndarray], metadata: dict[str, Any] | None = None) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hsc.trial_io import series_table

    sink = pa.BufferOutputStream()
    pq.write_table(series_table(series, metadata), sink, compression="zstd")
    return bytes(sink.getvalue().to_pybytes())


def _worker_system(layout: str, params_dict: dict[str, Any]) -> Any:
    key = ("system", layout, json.dumps(params_dict, sort_keys=True))
    if key not in _WORKER_CACHE:
        from hsc.system import paper_system

        _WORKER_CACHE[key] = paper_system(params=SystemParams.from_dict(params_dict), layout=layout)
    return _WORKER_CACHE[key]


def execute_trial(job: TrialJob) -> TrialOutcome:
    """Run one trial (in a worker): never raises; a failure comes back as ``error``."""
    started, t0 = now_utc(), time.perf_counter()
    try:
        fn = resolve_trial_fn(job.trial_fn)
        params = SystemParams.from_dict(job.params)
        rates = None
        if job.rates is not None:
            from hsc.sim.config import SimRates

            rates = SimRates(**job.rates)
        system = _worker_system(job.layout, job.params) if job.layout else None
        spec = job.spec
        result = fn(spec.condition, subject=spec.subject, seed=spec.seed, system=system, params=params,
                    rates=rates, timeout=job.timeout)
        metrics = {str(k): _plain(v) for k, v in dict(result.metrics).items()}
        series = dict(getattr(result, "series", None) or {})
        meta = getattr(result, "file_metadata", None)
        data = series_to_parquet(series, meta() if callable(meta) else None) if series else None
        return TrialOutcome(job.trial_id, job.spec, metrics, data, started, now_utc(), time.perf_counter() - t0)
    except Exception:
        return TrialOutcome(job.trial_id, job.spec, None, None, started, now_utc(), time.perf_counter() - t0,
                            error=traceback.format_exc())


def _watch_parent(parent_pid: int, interval: float = 0.5) -> None:
    original = os.getppid()
    while True:
        time.sleep(interval)
        if os.getppid() != original:
            os._exit(3)
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(3)
        except PermissionError:
            pass


def _worker_init(parent_pid: int) -> None:
    """Pool worker start-up: leave Ctrl-C to the study process (which stops the pool), and exit
    soon after the study process dies (e.g. SIGKILL)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="hsc-parent-watch").start()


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


# --------------------------------------------------------------------------- executors


def _run_serial(jobs: list[TrialJob], workers: int) -> Iterator[TrialOutcome]:
    del workers
    for job in jobs:
        yield execute_trial(job)


def _run_local(jobs: list[TrialJob], workers: int) -> Iterator[TrialOutcome]:
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_init,
                               initargs=(os.getpid(),))
    try:
        # Keep about two trials per worker queued: results stream back and an interrupt leaves little behind.
        queue = list(reversed(jobs))
        running: set[Future[TrialOutcome]] = set()
        while queue or running:
            while queue and len(running) < 2 * workers:
                running.add(pool.submit(execute_trial, queue.pop()))
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()
    except BrokenProcessPool as exc:
        pool.shutdown(wait=False, cancel_futures=True)
        raise StudyInterrupted(f"a worker process died ({exc}); the finished trials are stored, run the same "
                               "command again to resume") from exc
    except BaseException:  # interrupted, or the consumer stopped: do not wait for running trials
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_ray(jobs: list[TrialJob], workers: int | None, address: str | None) -> Iterator[TrialOutcome]:
    try:
        import ray
    except ImportError as exc:
        raise MissingExtra(f"executor 'ray' needs Ray: {install_hint('ray')}") from exc
    started_here = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address)
        else:
            ray.init(num_cpus=workers, include_dashboard=False)
        started_here = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=2)(execute_trial)
        refs = {remote.remote(job): job for job in jobs}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                job = refs.pop(ref)
                try:
                    yield ray.get(ref)
                except Exception as exc:  # the task's worker died: report, the trial stays redoable
                    now = now_utc()
                    yield TrialOutcome(job.trial_id, job.spec, None, None, now, now, 0.0,
                                       error=f"Ray task failed: {exc}")
    finally:
        if started_here:
            ray.shutdown()


# --------------------------------------------------------------------------- the study


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rates_dict(rates: Any) -> dict[str, Any] | None:
    if rates is None:
        return None
    if isinstance(rates, dict):
        from hsc.sim.config import SimRates

        rates = SimRates(**rates)  # validates
    return asdict(rates)


# planned trials a study may have unless asked for more: 12,500 subjects, far beyond any real study,
# and still a creation of seconds (10 M subjects would plan 80 M rows in one transaction)
MAX_PLANNED_TRIALS = 100_000


def study_config(subjects: int, *, seed: int = 0, params: SystemParams | str | Path | None = None,
                 practice: bool = False, timeout: float = 120.0, layout: str | Path | None = None,
                 rates: Any = None, trial_fn: str | TrialFn | None = None,
                 seed_scheme: str = "population", max_trials: int = MAX_PLANNED_TRIALS) -> StudyConfig:
    """The :class:`StudyConfig` a study folder is identified by (InvalidParameter beyond ``max_trials``)."""
    from hsc import __version__
    from hsc.layout import PAPER_LAYOUT

    if params is None or isinstance(params, str | Path):  # a set's name or a file; None: the set "study"
        from hsc.param_sets import resolve_params

        params = resolve_params(params)[0]
    if not isinstance(params, SystemParams):
        raise InvalidParameter(f"params must be a SystemParams or a TOML path, got {type(params).__name__}")
    if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not (math.isfinite(timeout)
                                                                                 and timeout > 0):
        raise InvalidParameter(f"timeout must be a finite number of seconds > 0, got {timeout!r}")
    toml = params.to_toml()
    layout_path = Path(layout).resolve() if layout is not None else PAPER_LAYOUT
    if not layout_path.is_file():
        raise InvalidParameter(f"layout file not found: {layout_path}")
    rates_dict = _rates_dict(rates)
    design = StudyDesign(subjects, seed, practice, seed_scheme)  # validates
    planned = design.subjects * (len(ALL_CONDITIONS) + (1 if practice else 0))
    if planned > max_trials:
        raise InvalidParameter(f"{subjects} subjects plan {planned} trials; a study has at most {max_trials} trials "
                               "unless asked for more (max_trials=, hsc study --max-trials N)")
    return StudyConfig(
        subjects=subjects, seed=seed, seed_scheme=seed_scheme, practice=bool(practice), timeout=float(timeout),
        params_toml=toml,
        param_hash=hashlib.sha256(toml.encode()).hexdigest(), layout=str(layout) if layout is not None else "paper",
        layout_hash=_file_hash(layout_path), rates_json=json.dumps(rates_dict, sort_keys=True),
        trial_fn=function_path(trial_fn or DEFAULT_TRIAL_FN), package_version=__version__)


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
              progress: bool = True, max_trials: int = MAX_PLANNED_TRIALS) -> StudySummary:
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
    one) or ``"serial"`` (this process).
    """
    if executor not in EXECUTORS:
        raise InvalidParameter(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidParameter(f"workers must be an integer >= 1, got {workers!r}")
    trial_fn = trial_fn or DEFAULT_TRIAL_FN
    if executor != "serial" and not isinstance(trial_fn, str):
        path = function_path(trial_fn)
        if "<" in path or resolve_trial_fn(path) is not trial_fn:
            raise InvalidParameter(f"the trial function {path} cannot be imported by worker processes; use a "
                                   "module-level function or executor='serial'")
    if isinstance(trial_fn, str):
        resolve_trial_fn(trial_fn)  # fail early, in this process, on a wrong name
    config = study_config(subjects, seed=seed, params=params, practice=practice, timeout=timeout, layout=layout,
                          rates=rates, trial_fn=trial_fn, seed_scheme=seed_scheme, max_trials=max_trials)
    _check_study_layout(layout, params)
    t_start = time.perf_counter()
    with StudyStore.create_simulated(out_dir, config) as store:
        store.lock()
        recovered = store.recover()
        pending = store.pending()
        counts = store.counts()
        n_workers = max(1, min(workers or os.cpu_count() or 1, max(len(pending), 1)))
        params_dict = SystemParams.from_dict(_toml_dict(config.params_toml)).to_dict()  # what the folder records
        rates_dict = json.loads(config.rates_json)
        layout_path = None if layout is None else str(Path(layout).resolve())
        jobs = [TrialJob(trial_id, spec, trial_fn, params_dict, rates_dict, layout_path, config.timeout)
                for trial_id, spec in pending]
        run_id = store.start_run(executor, n_workers)
        bar = _Progress(counts["total"], counts["done"], progress and bool(jobs), f"study {Path(out_dir).name}")
        ran = failed = 0
        failures: list[str] = []
        outcomes: Iterator[TrialOutcome] = iter(())
        try:
            if not jobs:
                pass
            elif executor == "local":
                outcomes = _run_local(jobs, n_workers)
            elif executor == "ray":
                outcomes = _run_ray(jobs, workers, address)
            else:
                outcomes = _run_serial(jobs, n_workers)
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
            bar.close()
            store.finish_run(run_id, ran - failed, failed, time.perf_counter() - t_start)
        counts = store.counts()
    return StudySummary(folder=Path(out_dir), total=counts["total"], done=counts["done"], failed=counts["failed"],
                        ran=ran, already_done=counts["done"] - (ran - failed), wall_time=time.perf_counter() - t_start,
                        executor=executor, workers=n_workers, recovered=recovered, failures=failures)


def _toml_dict(text: str) -> dict[str, Any]:
    import tomllib

    return tomllib.loads(text)
