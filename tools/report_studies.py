"""Side-by-side report of stored virtual studies against the targets of docs/study.md ("Shared control
that yields to the joint limits, studied again"): successes per condition, completion time and path
with failures counted at the timeout and over successful trials only, the longest commanded hold at a
joint limit (hsc.study.failures), eq 20 at the master port, and the commanded joint accelerations and
jerks against their limits (from each trial's series).

    python tools/report_studies.py LABEL=DIR [LABEL=DIR ...] [--timeout 120]

A folder without trial series (a stored database alone) gets the metrics' columns only.
"""

from __future__ import annotations

import argparse
import math
import sqlite3
import sys
from pathlib import Path

import numpy as np

from hsc.study.failures import HOLD_CAUSE, diagnose
from hsc.system import paper_system
from hsc.trial import STUDY_PARAMS
from hsc.trial_io import read_series

CONDITIONS = ("SHR", "SH", "SR", "S", "THR", "TH", "TR", "T")
T_CONTROL = 0.01  # [s] the study's control period


def _rows(folder: Path) -> list[dict]:
    conn = sqlite3.connect(f"file:{folder / 'study.sqlite'}?mode=ro", uri=True)
    try:
        trials = conn.execute("SELECT id, subject, condition, series_file FROM trials "
                              "WHERE status = 'done' AND practice = 0").fetchall()
        out = []
        for trial_id, subject, condition, series_file in trials:
            metrics = {name: (text if kind == "str" else value) for name, kind, value, text in conn.execute(
                "SELECT name, type, value, text FROM metrics WHERE trial_id = ?", (trial_id,))}
            out.append({"subject": int(subject), "condition": str(condition), "series": series_file, **metrics})
        return out
    finally:
        conn.close()


def _commanded_ratios(series: dict, limits: dict) -> tuple[float, float]:
    """Largest |delta qdot| / T / a_max and |delta^2 qdot| / T^2 / j_max of the sent commands, both arms."""
    worst_acc = worst_jerk = 0.0
    for arm in ("a", "b"):
        cmd = np.asarray(series[f"qdot_{arm}_cmd"], dtype=float)
        sent = np.vstack([np.zeros((1, cmd.shape[1])), cmd[:-1]])  # at rest before the first tick; last not sent
        acc = np.abs(np.diff(sent, axis=0)) / T_CONTROL
        jerk = np.abs(np.diff(sent, 2, axis=0)) / T_CONTROL**2
        worst_acc = max(worst_acc, float((acc / limits[f"acc_{arm}"]).max()))
        worst_jerk = max(worst_jerk, float((jerk / limits[f"jerk_{arm}"]).max()))
    return worst_acc, worst_jerk


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else math.nan


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("studies", nargs="+", metavar="LABEL=DIR")
    parser.add_argument("--timeout", type=float, default=120.0)
    args = parser.parse_args(argv)
    arm = paper_system(STUDY_PARAMS).arm_a
    c = STUDY_PARAMS.control
    limits = {"acc_a": np.array(c.acceleration_limit_a), "acc_b": np.array(c.acceleration_limit_b),
              "jerk_a": np.array(c.jerk_limit_a), "jerk_b": np.array(c.jerk_limit_b)}
    results = {}
    for spec in args.studies:
        label, _, folder = spec.partition("=")
        if not folder:
            print(f"report_studies: give LABEL=DIR, got {spec!r}", file=sys.stderr)
            return 2
        if not (Path(folder) / "study.sqlite").is_file():
            print(f"report_studies: {folder} holds no study (no study.sqlite)", file=sys.stderr)
            return 2
        rows = _rows(Path(folder))
        holds, surplus, acc, jerk = [], [], [], []
        for row in rows:
            path = Path(folder) / "trials" / str(row["series"])
            if row.get("port_surplus") is not None:
                surplus.append(float(row["port_surplus"]))
            if not path.exists():
                continue
            series = read_series(path)
            d = diagnose(series, arm.q_min, arm.q_max)
            holds.append((d.hold_time, row["condition"], row["subject"]))
            a, j = _commanded_ratios(series, limits)
            acc.append(a)
            jerk.append(j)
        results[label] = (rows, holds, surplus, acc, jerk)

    labels = list(results)
    print("| condition | " + " | ".join(f"{x}: success" for x in labels) + " |")
    print("|---|" + "---|" * len(labels))
    for cond in (*CONDITIONS, "all"):
        cells = []
        for label in labels:
            rows = [r for r in results[label][0] if cond == "all" or r["condition"] == cond]
            cells.append(f"{sum(bool(r['success']) for r in rows)} / {len(rows)}")
        print(f"| {cond} | " + " | ".join(cells) + " |")
    for metric, unit in (("completion_time", "s"), ("path_length", "m")):
        print(f"\n{metric} [{unit}], mean per condition: failures at the timeout (path: the whole trial's) / "
              "successful trials only (n)\n")
        print("| condition | " + " | ".join(labels) + " |")
        print("|---|" + "---|" * len(labels))
        for cond in CONDITIONS:
            cells = []
            for label in labels:
                rows = [r for r in results[label][0] if r["condition"] == cond]
                if metric == "completion_time":
                    counted = [float(r[metric]) if r["success"] else args.timeout for r in rows]
                else:
                    counted = [float(r[metric]) for r in rows]
                done = [float(r[metric]) for r in rows if r["success"]]
                cells.append(f"{_mean(counted):.1f} / {_mean(done):.1f} ({len(done)})" if metric == "completion_time"
                             else f"{_mean(counted):.2f} / {_mean(done):.2f} ({len(done)})")
            print(f"| {cond} | " + " | ".join(cells) + " |")
    print("\n| target | " + " | ".join(labels) + " |")
    print("|---|" + "---|" * len(labels))
    line = []
    for label in labels:
        holds = results[label][1]
        if not holds:
            line.append("no series")
            continue
        worst = max(holds)
        over = sum(1 for h in holds if h[0] > HOLD_CAUSE)
        line.append(f"{over} of {len(holds)} (longest {worst[0]:.1f} s, {worst[1]} {worst[2]})")
    print(f"| commanded hold at a joint limit > {HOLD_CAUSE:g} s | " + " | ".join(line) + " |")
    print("| eq 20 at the master port, largest surplus [J] (<= 0.05) | "
          + " | ".join(f"{max(results[x][2]):.3g}" if results[x][2] else "-" for x in labels) + " |")
    print("| commanded joint acceleration / limit, largest (<= 1) | "
          + " | ".join(f"{max(results[x][3]):.3f}" if results[x][3] else "-" for x in labels) + " |")
    print("| commanded joint jerk / limit, largest (<= 1) | "
          + " | ".join(f"{max(results[x][4]):.3f}" if results[x][4] else "-" for x in labels) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
