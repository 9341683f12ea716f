"""Coarser physics for searches: the same trials at the default 1 kHz and at coarser physics rates.

Runs every condition for ``--subjects`` simulated participants (population seed ``--seed``) once
per physics rate, with ``SimRates(physics_hz=HZ, allow_coarse_physics=True)`` below 1 kHz, and
prints a Markdown report: per rate and condition the successes, the mean completion time of the
successful trials, the collision events, A's path length and the peak cue force; the paired
differences against 1 kHz (same subject and condition); and the wall time per trial (median and
mean, and the wall time per simulated second, whose ratio is the speed-up; the trials of all rates
are interleaved on the same workers, so machine load hits them alike). Rates below 1 kHz run with
``allow_coarse_physics=True``, so no lower than ``COARSEST_PHYSICS_HZ``.
``--json FILE`` also writes the raw rows.

    python benchmarks/report_coarse_physics.py [--subjects 6] [--rates 1000,500] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

METRICS = ("completion_time", "collisions", "path_length", "peak_force")


def one(job: tuple[float, str, int, int, float]) -> dict[str, Any]:
    from hsc.sim.config import SimRates
    from hsc.trial import run_trial

    physics_hz, condition, subject, seed, timeout = job
    rates = SimRates(physics_hz=physics_hz, allow_coarse_physics=physics_hz < 1000.0)
    t0 = time.perf_counter()
    row: dict[str, Any] = {"physics_hz": physics_hz, "condition": condition, "subject": subject}
    try:
        m = run_trial(condition, subject, seed, rates=rates, timeout=timeout).metrics
    except Exception as exc:  # a plant that goes unstable raises: that is a result here
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return row
    row.update({k: m[k] for k in ("success", "duration", *METRICS)})
    row["wall_time"] = time.perf_counter() - t0
    return row


def _mean(values: list[float]) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def _fmt(value: float, spec: str = ".2f") -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


def report(rows: list[dict[str, Any]], rates: list[float], conditions: list[str], meta: dict[str, Any]) -> str:
    key = {(r["physics_hz"], r["condition"], r["subject"]): r for r in rows}
    subjects = sorted({r["subject"] for r in rows})
    ref = rates[0]
    lines = [f"# Coarse physics: {len(subjects)} subjects x {len(conditions)} conditions, seed {meta['seed']}, "
             f"timeout {meta['timeout']:g} s", "",
             f"hsc {meta['version']}, {meta['machine']}, {meta['workers']} worker processes, "
             f"{meta['wall']:.0f} s in all.",
             "", "Errors: " + (", ".join(f"{r['physics_hz']:g} Hz {r['condition']} {r['subject']}: {r['error']}"
                                         for r in rows if "error" in r) or "none"), ""]
    lines += ["## Per condition", "",
              "success n/N; completion [s] (mean of successes); collisions (events per trial); path [m]; "
              "peak force [N]", "",
              "| condition | " + " | ".join(f"{hz:g} Hz" for hz in rates) + " |",
              "|---|" + "---|" * len(rates)]
    for c in conditions + ["all"]:
        cells = []
        for hz in rates:
            rs = [r for r in rows if r["physics_hz"] == hz and (c == "all" or r["condition"] == c) and "error" not in r]
            ok = [r for r in rs if r["success"]]
            cells.append(f"{len(ok)}/{len(rs)}; {_fmt(_mean([r['completion_time'] for r in ok]))}; "
                         f"{_fmt(_mean([r['collisions'] for r in rs]))}; "
                         f"{_fmt(_mean([r['path_length'] for r in rs]), '.3f')}; "
                         f"{_fmt(_mean([r['peak_force'] for r in rs]))}")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    for hz in rates[1:]:
        lines += ["", f"## {hz:g} Hz - {ref:g} Hz, paired by subject and condition", "",
                  "| metric | mean diff | mean abs diff | largest abs diff | pairs |", "|---|---|---|---|---|"]
        pairs = [(key[(hz, c, s)], key[(ref, c, s)]) for c in conditions for s in subjects
                 if (hz, c, s) in key and (ref, c, s) in key and "error" not in key[(hz, c, s)]
                 and "error" not in key[(ref, c, s)]]
        flips = [(a["condition"], a["subject"]) for a, b in pairs if a["success"] != b["success"]]
        for metric in METRICS:
            d = np.array([float(a[metric]) - float(b[metric]) for a, b in pairs
                          if a[metric] is not None and b[metric] is not None])
            if d.size:
                lines.append(f"| {metric} | {d.mean():+.4g} | {np.abs(d).mean():.4g} | {np.abs(d).max():.4g} "
                             f"| {d.size} |")
        same = sum(a["collisions"] == b["collisions"] for a, b in pairs)
        lines += ["", f"Success differs in {len(flips)} of {len(pairs)} pairs"
                  + (f" ({', '.join(f'{c} {s}' for c, s in flips)})" if flips else "")
                  + f"; the collision count is the same in {same}."]
    # trials of another rate can last longer in simulated time: the speed-up compares wall per simulated second
    lines += ["", "## Wall time per trial", "", "| physics | median [s] | mean [s] | simulated [s] (mean) | "
              "wall per simulated second | speed-up |", "|---|---|---|---|---|---|"]

    def per_second(hz: float) -> float:
        rs = [r for r in rows if r["physics_hz"] == hz and "error" not in r]
        return sum(r["wall_time"] for r in rs) / sum(r["duration"] for r in rs)

    for hz in rates:
        rs = [r for r in rows if r["physics_hz"] == hz and "error" not in r]
        wall = [r["wall_time"] for r in rs]
        lines.append(f"| {hz:g} Hz | {_fmt(float(np.median(wall)))} | {_fmt(_mean(wall))} | "
                     f"{_fmt(_mean([r['duration'] for r in rs]))} | {per_second(hz):.3f} | "
                     f"{per_second(ref) / per_second(hz):.2f}x |")
    return "\n".join(lines) + "\n"


def main() -> None:
    from hsc.conditions import ALL_CONDITIONS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--subjects", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rates", default="1000,500", help="physics rates [Hz], the first is the reference")
    parser.add_argument("--conditions", default=",".join(c.name for c in ALL_CONDITIONS))
    parser.add_argument("--timeout", type=float, default=60.0, help="simulated seconds per trial (hsc tune's default)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None, help="also write the raw rows to this file")
    args = parser.parse_args()
    import hsc

    rates = [float(v) for v in args.rates.split(",")]
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    # interleaved: each (condition, subject) at every rate in turn, so load changes hit all rates alike
    jobs = [(hz, c, s, args.seed, args.timeout) for c in conditions for s in range(args.subjects) for hz in rates]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs))
    meta = {"seed": args.seed, "timeout": args.timeout, "version": hsc.__version__, "workers": args.workers,
            "machine": f"{platform.machine()} {platform.python_implementation()} {platform.python_version()}",
            "wall": time.perf_counter() - t0}
    print(report(rows, rates, conditions, meta))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1, default=float)


if __name__ == "__main__":
    main()
