"""Detection report: arm B servoing on its rendered camera over the study's eight conditions.

For ``--subjects`` simulated participants (population seed ``--seed``) and every condition, one
trial per vision: ``ideal`` (the true point, through the same camera source so it is measured the
same way), ``tag`` (the AprilTag on the parallelepiped), ``blob`` (its green) and ``tag+a`` (the
tag for B, and A's object from the cube's tag seen by the layout's scene camera). Writes a
Markdown report (``--out``, default docs/perception-report.md) with the detector's error against
the ideal projection (px at the rendered size and normalised), the share of images in which the
target was seen, at the border, occluded or lost, how often arm A hid it (ground truth, MuJoCo
rays), the error of the feature the controller used (detection plus latency), B's task error,
the trial metrics per vision and condition, and the real-time factor; plus the raw rows as JSON.

    MUJOCO_GL=egl python benchmarks/report_perception.py [--subjects 3] [--workers 1]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

VISIONS = ("ideal", "tag", "blob", "tag+a")  # tag+a: A's object from the scene camera too


def one(job: tuple[str, str, int, int, float]) -> dict[str, Any]:
    from hsc.perception.sim import SimVision
    from hsc.trial import run_trial

    vision, condition, subject, seed, timeout = job
    mode, _, a = vision.partition("+")
    result = run_trial(condition, subject, seed, timeout=timeout, objects=SimVision(mode, perceive_a=a == "a").source)
    row = {k: v for k, v in result.metrics.items() if isinstance(v, int | float | str | bool) or v is None}
    row["vision"] = vision
    return row


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    values = [float(r[key]) for r in rows if r.get(key) is not None and math.isfinite(float(r[key]))]
    return float(np.mean(values)) if values else math.nan


def _fmt(value: float, digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def report(rows: list[dict[str, Any]], args: argparse.Namespace, wall: float) -> str:
    from hsc.conditions import ALL_CONDITIONS
    from hsc.devices.sim_camera import CameraTiming

    timing = CameraTiming()
    by = {v: [r for r in rows if r["vision"] == v] for v in VISIONS}
    lines = [
        "# Perception report: arm B on its rendered camera",
        "",
        f"Produced by `benchmarks/report_perception.py --subjects {args.subjects} --seed {args.seed}` "
        f"({len(rows)} trials, {wall / 60:.1f} min on {platform.processor() or platform.machine()}, "
        f"{args.workers} worker(s)). Camera: {timing.width} x {timing.height} px, {timing.rate_hz:g} Hz, "
        f"{1e3 * timing.latency:.0f} ms latency; each trial's numbers pooled over its images (detector) or "
        "ticks (used feature, B's task), then averaged over the trials of a vision.",
        "",
        "## Detection against the ideal projection",
        "",
        "| vision | images | seen | at border | occluded | lost | A hides target | err px p50 | err px p95 | "
        "err px max | err norm p50 | err norm p95 | depth err p50 | used err px p50 | used err px p95 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in ("tag", "blob", "tag+a"):
        r = by[v]
        lines.append(f"| {v} | {sum(int(x['perception_frames'] or 0) for x in r)} | "
                     + " | ".join(_fmt(100 * _mean(r, f"perception_{k}"), 1) + " %" for k in
                                  ("seen", "at_border", "occluded", "lost", "occluded_by_a"))
                     + " | " + " | ".join(_fmt(_mean(r, f"perception_{k}"), d) for k, d in
                                          (("err_px_p50", 2), ("err_px_p95", 2), ("err_px_max", 2),
                                           ("err_norm_p50", 4), ("err_norm_p95", 4)))
                     + f" | {_fmt(100 * _mean(r, 'perception_depth_err_p50'), 1)} % | "
                     + " | ".join(_fmt(_mean(r, f"perception_{k}"), 2) for k in ("used_err_px_p50", "used_err_px_p95"))
                     + " |")
    r = by["tag+a"]
    lines += ["", "## Arm A's object perceived by the scene camera (vision tag+a)", "",
              "| images | seen | at border | occluded | lost | err p50 [mm] | err p95 [mm] | used err p50 [mm] | "
              "used err p95 [mm] | used err max [mm] |", "|---|---|---|---|---|---|---|---|---|---|",
              f"| {sum(int(x.get('perception_a_frames') or 0) for x in r)} | "
              + " | ".join(_fmt(100 * _mean(r, f"perception_a_{k}"), 1) + " %" for k in
                           ("seen", "at_border", "occluded", "lost"))
              + " | " + " | ".join(_fmt(_mean(r, f"perception_a_{k}"), 2) for k in
                                   ("err_mm_p50", "err_mm_p95", "used_err_mm_p50", "used_err_mm_p95",
                                    "used_err_mm_max")) + " |"]
    lines += ["", "## B's task and the trial metrics, per vision (mean over subjects and conditions)", "",
              "| vision | success | completion time [s] | collisions | min distance [m] | peak force [N] | "
              "B task err mean [-] | B task err max [-] | target out of view | real-time factor |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for v in VISIONS:
        r = by[v]
        rtf = sum(float(x["duration"]) for x in r) / max(sum(float(x["wall_time"]) for x in r), 1e-9)
        lines.append(f"| {v} | {_fmt(100 * _mean(r, 'success'), 0)} % | {_fmt(_mean(r, 'completion_time'))} | "
                     f"{_fmt(_mean(r, 'collisions'))} | {_fmt(_mean(r, 'min_distance'), 4)} | "
                     f"{_fmt(_mean(r, 'peak_force'))} | {_fmt(_mean(r, 'perception_task_err_mean'), 4)} | "
                     f"{_fmt(_mean(r, 'perception_task_err_max'), 4)} | "
                     f"{_fmt(100 * _mean(r, 'perception_out_of_view'), 1)} % | {rtf:.2f} |")
    lines += ["", "## Per condition: completion time [s] / B's task error max [-] / A hides the target", "",
              "| condition | " + " | ".join(VISIONS) + " |", "|---|" + "---|" * len(VISIONS)]
    for cond in ALL_CONDITIONS:
        cells = []
        for v in VISIONS:
            r = [x for x in by[v] if x["condition"] == cond.name]
            hide = _mean(r, "perception_occluded_by_a")
            cells.append(f"{_fmt(_mean(r, 'completion_time'))} / {_fmt(_mean(r, 'perception_task_err_max'), 4)}"
                         + ("" if v == "ideal" else f" / {_fmt(100 * hide, 1)} %"))
        lines.append(f"| {cond.name} | " + " | ".join(cells) + " |")
    lines += ["", "Real-time factor: simulated seconds per wall-clock second of the whole trial (controller, "
              "participant, master, physics, and with a detector the rendering and detection of every image); "
              "see benchmarks/bench_perception.py for the per-image cost.", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--subjects", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", default="docs/perception-report.md")
    args = parser.parse_args()
    from hsc.conditions import ALL_CONDITIONS

    jobs = [(v, c.name, s, args.seed, args.timeout) for s in range(args.subjects) for c in ALL_CONDITIONS
            for v in VISIONS]
    start = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(one, jobs))
    else:
        rows = [one(job) for job in jobs]
    wall = time.perf_counter() - start
    out = Path(args.out)
    out.write_text(report(rows, args, wall))
    out.with_suffix(".json").write_text(json.dumps(rows, indent=1, default=str))
    print(f"wrote {out} and {out.with_suffix('.json')} ({len(rows)} trials, {wall:.0f} s)")


if __name__ == "__main__":
    main()
