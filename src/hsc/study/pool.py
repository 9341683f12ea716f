"""Workers that run simulated trials, shared by the study runner and the tuner.

A :class:`TrialJob` is everything one trial needs (picklable, no open handles); a worker runs it
with :func:`execute_trial` and returns a :class:`TrialOutcome` (metrics and the series as Parquet
bytes, or the error), never raising. A :class:`TrialPool` keeps its workers across batches:
``"local"`` a process pool (one worker per core by default), ``"ray"`` Ray tasks on a local or
remote cluster, ``"serial"`` this process (debugging; closures as trial functions). Results
stream back as trials finish, so the caller can store each at once and a killed run loses only
the trials that were running.
"""

from __future__ import annotations

import importlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np

from hsc.errors import HscError, InvalidParameter
from hsc.extras import MissingExtra, install_hint
from hsc.params import SystemParams
from hsc.study.design import TrialSpec
from hsc.study.store import now_utc

EXECUTORS = ("local", "ray", "serial")
# The process pool's queues hold semaphores, which multiprocessing's resource tracker (a process of its own)
# removes when this process dies without closing the pool (killed). It then warns "There appear to be N leaked
# semaphore objects to clean up at shutdown" on the study's stderr, after the study has already said how to
# resume, though the semaphores are removed. The tracker takes its warning filters from this process's -W
# options when it starts: this one silences that warning there, and nothing else.
_TRACKER_WARNING = "ignore:resource_tracker:UserWarning"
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


def check_importable(trial_fn: str | TrialFn, executor: str) -> None:
    """Worker processes import the trial function by name: refuse one they could not find."""
    if executor != "serial" and not isinstance(trial_fn, str):
        path = function_path(trial_fn)
        if "<" in path or resolve_trial_fn(path) is not trial_fn:
            raise InvalidParameter(f"the trial function {path} cannot be imported by worker processes; use a "
                                   "module-level function or executor='serial'")
    if isinstance(trial_fn, str):
        resolve_trial_fn(trial_fn)  # fail early, in this process, on a wrong name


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
    """Pool worker start-up: leave Ctrl-C to the parent (which stops the pool), and exit soon after
    the parent dies (e.g. SIGKILL)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="hsc-parent-watch").start()


# --------------------------------------------------------------------------- the pool


class TrialPool:
    """Workers kept across batches of trials (module docstring); use as a context manager.

    ``workers``: processes (``"local"``, default ``os.cpu_count()``) or CPUs of a local Ray
    cluster (``"ray"``, default all); ``address`` joins an existing Ray cluster instead.
    """

    def __init__(self, executor: str = "local", workers: int | None = None, address: str | None = None) -> None:
        if executor not in EXECUTORS:
            raise InvalidParameter(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise InvalidParameter(f"workers must be an integer >= 1, got {workers!r}")
        self.executor, self.workers, self.address = executor, workers, address
        self._processes: ProcessPoolExecutor | None = None
        self._ray_remote: Any = None
        self._ray_started_here = False

    def __enter__(self) -> TrialPool:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(wait=kind is None)

    def close(self, wait: bool = True) -> None:
        if self._processes is not None:
            self._processes.shutdown(wait=wait, cancel_futures=not wait)
            self._processes = None
        if self._ray_started_here:
            import ray

            ray.shutdown()
            self._ray_started_here = False
        self._ray_remote = None

    def run(self, jobs: Iterable[TrialJob]) -> Iterator[TrialOutcome]:
        """The outcomes of ``jobs``, in the order they finish."""
        jobs = list(jobs)
        if not jobs:
            return iter(())
        if self.executor == "serial":
            return (execute_trial(job) for job in jobs)
        if self.executor == "ray":
            return self._run_ray(jobs)
        return self._run_local(jobs)

    def _run_local(self, jobs: list[TrialJob]) -> Iterator[TrialOutcome]:
        workers = self.workers or os.cpu_count() or 1
        if self._processes is None:
            if _TRACKER_WARNING not in sys.warnoptions:  # before the first semaphore starts the tracker
                sys.warnoptions.append(_TRACKER_WARNING)
            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
            self._processes = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_init,
                                                  initargs=(os.getpid(),))
        pool = self._processes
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
            self.close(wait=False)
            raise StudyInterrupted(f"a worker process died ({exc}); the finished trials are stored, run the same "
                                   "command again to resume") from exc
        except BaseException:  # interrupted, or the consumer stopped: do not wait for running trials
            self.close(wait=False)
            raise

    def _run_ray(self, jobs: list[TrialJob]) -> Iterator[TrialOutcome]:
        try:
            import ray
        except ImportError as exc:
            raise MissingExtra(f"executor 'ray' needs Ray: {install_hint('ray')}") from exc
        if not ray.is_initialized():
            if self.address:
                ray.init(address=self.address)
            else:
                ray.init(num_cpus=self.workers, include_dashboard=False)
            self._ray_started_here = True
        if self._ray_remote is None:
            self._ray_remote = ray.remote(num_cpus=1, max_retries=2)(execute_trial)
        refs = {self._ray_remote.remote(job): job for job in jobs}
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
