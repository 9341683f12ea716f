"""Benchmark: the Force Dimension device servo's rate, seen from the SDK's side of the servo.

``hsc run --robot sim --device forcedimension --condition SHR`` runs as a child process against
the stand-in of the SDK library (tests/native/standin_libdrd.c, built here), which stamps every
force command it receives with CLOCK_MONOTONIC and writes them out at exit. From those stamps (not
from the servo's own counters) it prints, per run: the mean rate, the interval between two force
commands (p50, p99, max) and how many intervals exceeded 3 ms, and checks that every command was
finite and within the omega.6's 12 N.

    python benchmarks/bench_device_servo.py [--seconds 10] [--runs 3] [--load] [--no-realtime]

``--load`` keeps two simulated trials (``hsc trial``) running beside it, both cores busy.
``--no-realtime`` runs the servo thread without real-time scheduling (``realtime=false``).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import standin_libdrd  # noqa: E402

GAP = 3e-3  # [s] the target's largest gap


def _cpu_times() -> tuple[float, float]:
    """(busy, total) CPU seconds of the whole machine so far (/proc/stat, all cores)."""
    with open("/proc/stat") as f:
        fields = [float(x) for x in f.readline().split()[1:]]
    tick = os.sysconf("SC_CLK_TCK")
    idle = fields[3] + fields[4]  # idle, iowait
    return (sum(fields) - idle) / tick, sum(fields) / tick


def _loaders(stop: threading.Event, tmp: Path, hsc_bin: str) -> None:
    """Two simulated trials at a time, restarted until ``stop``."""
    procs: list[subprocess.Popen] = []
    i = 0
    while not stop.is_set():
        procs = [p for p in procs if p.poll() is None]
        while len(procs) < 2:
            procs.append(subprocess.Popen([hsc_bin, "trial", "--condition", "SHR", "--subject", str(i % 15), "--out",
                                           str(tmp / f"load{i}")], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
            i += 1
        stop.wait(0.2)
    for p in procs:
        p.terminate()
        p.wait()


def one_run(library: Path, tmp: Path, seconds: float, realtime: bool, index: int) -> dict[str, float]:
    log = tmp / f"forces{index}.bin"
    env = {**os.environ, "HSC_STANDIN_FD_LOG": str(log)}
    command = [sys.executable, "-m", "hsc.cli", "run", "--robot", "sim", "--device", "forcedimension",
               "--condition", "SHR", "--duration", f"{seconds:g}", "--device-option", f"sdk_library={library}",
               "--robot-timeout", "5",  # the servo is measured: a slow start on a loaded machine must not end the run
               "--device-option", f"realtime={'true' if realtime else 'false'}"]
    result = subprocess.run(command, capture_output=True, text=True, env=env)
    if result.returncode != 0:
        raise SystemExit(f"hsc run failed: {result.stderr.strip().splitlines()[-1] if result.stderr else '?'}")
    records = np.fromfile(log).reshape(-1, 7)
    t = records[:, 0]
    # the servo runs from open to close; the run's own duration is the part measured
    dt = np.diff(t)
    forces = records[:, 1:4]
    return {"n": len(t), "rate": (len(t) - 1) / (t[-1] - t[0]), "p50": np.percentile(dt, 50) * 1e3,
            "p99": np.percentile(dt, 99) * 1e3, "max": dt.max() * 1e3, "gaps": int(np.sum(dt > GAP)),
            "finite": bool(np.all(np.isfinite(records))), "at": float(t[int(np.argmax(dt))] - t[0]),
            "span": float(t[-1] - t[0]),
            "fmax": float(np.max(np.linalg.norm(forces, axis=1)))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--load", action="store_true", help="two simulated trials beside the measurement")
    parser.add_argument("--no-realtime", action="store_true", help="the servo thread without SCHED_FIFO")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    library = standin_libdrd.build(tmp / "sdk")
    hsc_bin = str(Path(sys.executable).with_name("hsc"))
    stop = threading.Event()
    loader = threading.Thread(target=_loaders, args=(stop, tmp, hsc_bin), daemon=True) if args.load else None
    with open("/proc/loadavg") as f:
        load_before = f.read().split()[0]
    if loader is not None:
        loader.start()
    busy0, total0 = _cpu_times()
    own0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        results = [one_run(library, tmp, args.seconds, not args.no_realtime, i) for i in range(args.runs)]
    finally:
        stop.set()
        if loader is not None:
            loader.join()
    busy1, total1 = _cpu_times()
    own1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open("/proc/loadavg") as f:
        load_after = f.read().split()[0]
    own = (own1.ru_utime + own1.ru_stime) - (own0.ru_utime + own0.ru_stime)  # hsc run (and the load's trials)
    others = max(0.0, (busy1 - busy0) - own) / max(total1 - total0, 1e-9)
    label = (f"{'under load (two trials beside it)' if args.load else 'no load added'}, "
             f"{'real-time' if not args.no_realtime else 'normal'} scheduling, load average {load_before} -> "
             f"{load_after}, other processes used {100 * others:.0f} % of the {os.cpu_count()} cores")
    print(f"device servo, hsc run --robot sim --device forcedimension --condition SHR, {args.seconds:g} s x "
          f"{args.runs}; {label}")
    print(f"{'run':>3} {'commands':>8} {'rate Hz':>8} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'>3 ms':>6} "
          f"{'max |f| N':>9}  largest gap at")
    ok = True
    for i, r in enumerate(results):
        print(f"{i:>3} {r['n']:>8} {r['rate']:>8.1f} {r['p50']:>7.3f} {r['p99']:>7.3f} {r['max']:>7.3f} "
              f"{r['gaps']:>6} {r['fmax']:>9.3f}  {r['at']:.2f} s of {r['span']:.2f} s")
        ok &= r["finite"] and r["fmax"] <= 12.0 + 1e-9
    if not ok:
        print("a command was not finite or above 12 N", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
