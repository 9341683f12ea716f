# ruff: noqa: E501  (the markdown table rows of the report are kept one per line)
"""Report: are the commands of a full virtual study smooth, hardware-feasible and passive?

Runs every trial of an N-subject study (default 15 subjects x 8 conditions, seed 0, the study's
parameters ``hsc.trial.STUDY_PARAMS``) with ``hsc.trial.run_trial`` in a process pool, and
measures per trial, from the logged series at the control rate (T = 10 ms):

* peak |q_ddot| per arm: second finite differences of the logged joint positions q_a, q_b,
  (q[k+1] - 2 q[k] + q[k-1]) / T^2, as a ratio to the configured per-joint acceleration limit
  (target: <= 1.05); the same for the commanded joint velocities (first differences / T) and
  their jerk (second differences / T^2) when they are available (the series column
  ``qdot_a_cmd``; otherwise recorded here from the controller's commands);
* no limit cycle, in every haptic trial: the share of the cue's power above 5 Hz in its AC
  power (periodogram of each translational component of f_m, mean removed, Hann window;
  target <= 5 %), and the total variation of |f_m| over its range (target <= 4);
* the energy inequality (eq 20) at the master port: the monitor's surplus [J] (target
  <= 0.05 J), and, where the series has a ``tank_energy`` column, the tank's lowest level;
* success, A-B collisions and completion times per condition.

Writes ``<out>/commands-report-<label>.md`` (summary and per-trial tables), ``.json`` (all
numbers) and three figures: the cue's spectrum, histograms of |q_ddot| per arm, and the cue of
SHR, subject 0, around the limit cycle the issue names (t = 8.5-10.5 s).

    python benchmarks/report_commands.py --label before [--subjects 15] [--workers 2] [--out docs]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from hsc.cue_smoothness import FADE_IN, HIGH_FREQUENCY, cue_smoothness, high_frequency_share

CONDITIONS = ("SHR", "SH", "SR", "S", "THR", "TH", "TR", "T")
HAPTIC = ("SHR", "SH", "THR", "TH")
T_CONTROL = 0.01  # [s] the study's control period (SimRates() default)
# Fallback limits when the parameters have none (the code before the limits existed): the defaults
# the limits were introduced with (docs/control.md, "Joint acceleration and jerk limits").
FALLBACK_ACCELERATION = (7.5, 7.5, 7.5, 15.0, 15.0, 15.0)  # [rad/s^2]
FALLBACK_JERK = (375.0, 375.0, 375.0, 750.0, 750.0, 750.0)  # [rad/s^3]
FOLLOWING_FREE = 0.005  # [rad] servo following error below which the arm moves freely (former measure)
CONTACT_WINDOW = 0.05  # [s] ticks this close to an impact of the arm count as contact, not free motion
TRACE_WINDOW = (8.5, 10.5)  # [s] SHR subject 0 seed 0: the former limit cycle at 9.0-9.7 s
HIST_EDGES = np.concatenate([[0.0], np.geomspace(0.1, 1000.0, 41)])  # [rad/s^2]


def _limits(params: Any) -> dict[str, np.ndarray]:
    control = params.control
    out = {}
    for arm in ("a", "b"):
        acc = getattr(control, f"acceleration_limit_{arm}", None)
        jerk = getattr(control, f"jerk_limit_{arm}", None)
        out[f"acc_{arm}"] = np.asarray(acc if acc else FALLBACK_ACCELERATION, dtype=float)
        out[f"jerk_{arm}"] = np.asarray(jerk if jerk else FALLBACK_JERK, dtype=float)
    out["configured"] = np.array(getattr(control, "acceleration_limit_a", None) is not None)
    return out


def _record_commands() -> list[tuple[np.ndarray, np.ndarray]]:
    """Wrap SharedController.step (in this worker process only) to keep each tick's joint command."""
    from hsc.control import controller as module

    store: list[tuple[np.ndarray, np.ndarray]] = []
    original = module.SharedController.step
    if getattr(original, "_report_wrapped", False):
        original = original.__wrapped__  # type: ignore[attr-defined]

    def step(self: Any, observation: Any, master_twist: Any) -> Any:
        command = original(self, observation, master_twist)
        store.append((np.array(command.qdot_a, dtype=float), np.array(command.qdot_b, dtype=float)))
        return command

    step._report_wrapped = True  # type: ignore[attr-defined]
    step.__wrapped__ = original  # type: ignore[attr-defined]
    module.SharedController.step = step  # type: ignore[method-assign]
    return store


def _surplus(metrics: dict[str, Any]) -> float | None:
    """Largest eq-20 surplus [J]: a numeric metric when the trial has one, else read from the verdict
    ("passive" only says the surplus stayed within the monitor's tolerance: reported as None)."""
    for key in ("passivity_surplus", "passivity_max_surplus", "max_surplus", "surplus"):
        value = metrics.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    verdict = str(metrics.get("passivity", ""))  # reports written before the numeric keys
    numbers = [float(x) for x in re.findall(r"([-+0-9.eE]+) J", verdict)]
    return max(numbers) if numbers else None


def _arm_contacts(plant: Any) -> tuple[frozenset, frozenset]:
    """Per arm, the geom pairs (arm geom, other geom) in contact now, the arm's own geoms excluded."""
    data, scene = plant.data, plant.scene
    out = []
    for index in (scene.arm_a, scene.arm_b):
        own = set(index.geoms.tolist())
        pairs = set()
        for i in range(data.ncon):
            g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
            if (g1 in own) != (g2 in own):
                pairs.add((g1, g2) if g1 in own else (g2, g1))
        out.append(frozenset(pairs))
    return out[0], out[1]


def _near_contact(sets: list[frozenset], cube_geom_pairs: frozenset | None, n: int) -> np.ndarray:
    """Ticks within +-CONTACT_WINDOW of an impact of the arm: a tick where its set of contacts with anything
    else changes (a contact starts or ends: A-B, belt, floor, the fingers closing on or letting go of the
    cube), or where it touches anything but a cube held between two of its geoms (pushing on B, the belt,
    the floor, or the cube with one finger)."""
    k_win = int(round(CONTACT_WINDOW / T_CONTROL))
    mark = np.zeros(n, dtype=bool)
    for k in range(min(n, len(sets))):
        cur = sets[k]
        changed = k > 0 and cur != sets[k - 1]
        if cube_geom_pairs is None:
            pushing = bool(cur)
        else:
            on_cube = cur & cube_geom_pairs
            # the cube counts as held (not an impact) only while two of the arm's geoms (the fingers) touch it
            pushing = bool(cur - cube_geom_pairs) or (bool(on_cube) and len({g for g, _ in on_cube}) < 2)
        if changed or pushing:
            mark[max(0, k - k_win):k + k_win + 1] = True
    return mark


def _params(overrides: dict[str, Any]) -> Any:
    from hsc.trial import STUDY_PARAMS

    return STUDY_PARAMS.with_overrides(overrides) if overrides else STUDY_PARAMS


def _trial(job: tuple[str, int, int, float, dict[str, Any]]) -> dict[str, Any]:
    from hsc.trial import run_trial

    condition, subject, seed, timeout, overrides = job
    params = _params(overrides)
    store = _record_commands()
    following: list[tuple[float, float]] = []
    contacts: list[tuple[frozenset, frozenset]] = []

    def record_following_error(plant: Any, t: float) -> None:
        state = plant.state()
        following.append((float(np.abs(state.q_ref_a - state.q_a).max()), float(np.abs(state.q_ref_b - state.q_b).max())))
        contacts.append(_arm_contacts(plant))

    cube_geoms: set[int] = set()

    def record(plant: Any, t: float) -> None:
        if not cube_geoms:
            cube_geoms.add(int(plant.scene.objects["cube"].geom))
        record_following_error(plant, t)

    start = time.perf_counter()
    try:
        result = run_trial(condition, subject, seed, timeout=timeout, params=params if overrides else None,
                           frame_callback=record)
    except TypeError:  # a trial without the per-tick callback
        following.clear()
        result = run_trial(condition, subject, seed, timeout=timeout, params=params if overrides else None)
    wall = time.perf_counter() - start
    series, metrics = result.series, result.metrics
    limits = _limits(params)
    t = np.asarray(series["t"], dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else T_CONTROL
    out: dict[str, Any] = {"condition": condition, "subject": subject, "seed": seed, "wall": wall,
                           "success": bool(metrics["success"]), "reason": metrics["reason"],
                           "completion_time": metrics["completion_time"], "collisions": int(metrics["collisions"]),
                           "path_length": float(metrics["path_length"]), "duration": float(metrics["duration"]),
                           "passive_port": metrics.get("passive_port"), "passive_with_h": metrics.get("passive_with_h"),
                           # eq 20 at the master port (device + the cue's tank): the target
                           "surplus": (float(metrics["port_surplus"]) if metrics.get("port_surplus") is not None
                                       else _surplus(metrics)),
                           # eq 20 with the storage of eq 18 (H included): reported, not a target
                           "surplus_with_h": _surplus(metrics),
                           "tank_withheld": metrics.get("tank_withheld"), "tank_scaled_samples":
                               metrics.get("tank_scaled_samples")}
    for arm in ("a", "b"):
        q = np.asarray(series[f"q_{arm}"], dtype=float)
        acc = np.abs(q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2 if len(q) > 2 else np.zeros((0, q.shape[1]))
        limit = limits[f"acc_{arm}"]
        out[f"peak_acc_{arm}"] = float(acc.max()) if acc.size else 0.0
        out[f"peak_acc_ratio_{arm}"] = float((acc / limit).max()) if acc.size else 0.0
        out[f"share_above_limit_{arm}"] = float((acc > limit).any(axis=1).mean()) if acc.size else 0.0
        out[f"hist_acc_{arm}"] = np.histogram(acc.ravel(), bins=HIST_EDGES)[0].tolist()
        # free motion: no impact of this arm within +-CONTACT_WINDOW of the three ticks of the difference
        # (_near_contact); the contact ticks are reported on their own
        if len(following) == len(q) and acc.size:
            fe = np.array([row[0 if arm == "a" else 1] for row in following])
            out[f"max_following_error_{arm}"] = float(fe.max())
        if len(contacts) == len(q) and acc.size:
            sets = [row[0 if arm == "a" else 1] for row in contacts]
            cube_pairs = None
            if arm == "a":
                cube_pairs = frozenset(pair for row in sets for pair in row if pair[1] in cube_geoms)
            near = _near_contact(sets, cube_pairs, len(q))
            free = ~(near[2:] | near[1:-1] | near[:-2])
            ratio = (acc / limit).max(axis=1)
            out[f"peak_acc_ratio_free_{arm}"] = float(ratio[free].max()) if free.any() else 0.0
            out[f"peak_acc_ratio_contact_{arm}"] = float(ratio[~free].max()) if (~free).any() else 0.0
            out[f"contact_ticks_{arm}"] = int((~free).sum())
            out[f"free_ticks_over_1.05_{arm}"] = int((ratio[free] > 1.05).sum())
        key = f"qdot_{arm}_cmd"
        if key in series:
            cmd = np.asarray(series[key], dtype=float)
            out["command_source"] = "series"
        elif len(store) == len(t):
            cmd = np.array([row[0 if arm == "a" else 1] for row in store])
            out["command_source"] = "recorded"
        else:
            cmd = None
            out["command_source"] = "none"
        if cmd is not None and len(cmd) > 3:
            # the last row is the final state: its command was never sent
            sent = np.vstack([np.zeros((1, cmd.shape[1])), cmd[:-1]])  # the arm is at rest before the first tick
            a_cmd = np.abs(np.diff(sent, axis=0)) / dt
            j_cmd = np.abs(np.diff(sent, 2, axis=0)) / dt**2
            out[f"peak_cmd_acc_ratio_{arm}"] = float((a_cmd / limit).max())
            out[f"peak_cmd_jerk_ratio_{arm}"] = float((j_cmd / limits[f"jerk_{arm}"]).max())
            out[f"cmd_finite_{arm}"] = bool(np.isfinite(cmd).all())
    f = np.asarray(series["f_m"], dtype=float)[:, :3]
    fnorm = np.linalg.norm(f, axis=1)
    share, freq, spectrum = high_frequency_share(f, dt)
    rng = float(fnorm.max() - fnorm.min()) if fnorm.size else 0.0
    tv = float(np.abs(np.diff(fnorm)).sum()) if fnorm.size > 1 else 0.0
    out["hf_share"] = share
    out["tv_over_range"] = tv / rng if rng > 1e-9 else 0.0
    # the same without the clutch's own steps (hsc.cue_smoothness): the ticks unclutched and past the
    # fade-in; the spectrum with the clutched ticks and the fade-ins bridged by straight lines; per
    # stroke, each unclutched stretch's TV over its own range, summed over the strokes (the whole-trial
    # range counts a long trial's many strokes against one range)
    clutch = np.asarray(series["clutch"], dtype=bool) if "clutch" in series else np.zeros(len(t), dtype=bool)
    smooth = cue_smoothness(t, f, clutch, FADE_IN)
    out["hf_share_unclutched"] = smooth["hf_share"]
    out["tv_over_range_unclutched"] = smooth["tv_over_range"]
    out["tv_over_stroke_ranges"] = smooth["tv_per_stroke"]
    out["force_range"] = rng
    # spectrum on a common grid (0-50 Hz, 0.25 Hz bins), normalised to the AC power, for the figure
    grid = np.arange(0.0, 50.0 + 1e-9, 0.25)
    if freq.size:
        total = spectrum[1:].sum()
        density = spectrum / total if total > 1e-18 else spectrum * 0
        binned = np.histogram(freq, bins=np.append(grid, 50.25), weights=density)[0]
        out["spectrum"] = binned.tolist()
    else:
        out["spectrum"] = np.zeros(grid.size).tolist()
    if "tank_energy" in series:
        tank = np.asarray(series["tank_energy"], dtype=float)
        out["tank_min"] = float(tank.min()) if tank.size else None
    if condition == "SHR" and subject == 0:
        lo, hi = TRACE_WINDOW
        mask = (t >= lo) & (t <= hi)
        out["trace"] = {"t": t[mask].tolist(), "f_m": f[mask].tolist(), "d_min": np.asarray(series["d_min"])[mask].tolist(),
                        "speed_b": np.asarray(series["speed_b"])[mask].tolist(), "mode": [str(m) for m in
                                                                                          np.asarray(series["mode"])[mask]]}
    return out


def _fmt(value: Any, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return "-"
    return format(value, spec)


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    haptic = [r for r in rows if r["condition"] in HAPTIC]
    summary: dict[str, Any] = {"trials": len(rows), "haptic_trials": len(haptic)}
    for arm in ("a", "b"):
        ratios = [r[f"peak_acc_ratio_{arm}"] for r in rows]
        summary[f"max_peak_acc_ratio_{arm}"] = max(ratios)
        summary[f"max_peak_acc_{arm}"] = max(r[f"peak_acc_{arm}"] for r in rows)
        summary[f"trials_over_1.05_{arm}"] = sum(x > 1.05 for x in ratios)
        free = [r[f"peak_acc_ratio_free_{arm}"] for r in rows if f"peak_acc_ratio_free_{arm}" in r]
        summary[f"max_peak_acc_ratio_free_{arm}"] = max(free) if free else None
        summary[f"trials_over_1.05_free_{arm}"] = sum(x > 1.05 for x in free)
        contact = [r[f"peak_acc_ratio_contact_{arm}"] for r in rows if f"peak_acc_ratio_contact_{arm}" in r]
        summary[f"max_peak_acc_ratio_contact_{arm}"] = max(contact) if contact else None
        summary[f"trials_over_1.05_contact_{arm}"] = sum(x > 1.05 for x in contact)
        summary[f"mean_share_ticks_above_limit_{arm}"] = float(np.mean([r[f"share_above_limit_{arm}"] for r in rows]))
        cmd = [r.get(f"peak_cmd_acc_ratio_{arm}") for r in rows if r.get(f"peak_cmd_acc_ratio_{arm}") is not None]
        jerk = [r.get(f"peak_cmd_jerk_ratio_{arm}") for r in rows if r.get(f"peak_cmd_jerk_ratio_{arm}") is not None]
        summary[f"max_cmd_acc_ratio_{arm}"] = max(cmd) if cmd else None
        summary[f"max_cmd_jerk_ratio_{arm}"] = max(jerk) if jerk else None
    summary["max_hf_share"] = max(r["hf_share"] for r in haptic) if haptic else None
    summary["haptic_trials_hf_over_5pc"] = sum(r["hf_share"] > 0.05 for r in haptic)
    summary["max_hf_share_unclutched"] = max(r["hf_share_unclutched"] for r in haptic) if haptic else None
    summary["haptic_trials_hf_unclutched_over_5pc"] = sum(r["hf_share_unclutched"] > 0.05 for r in haptic)
    summary["max_tv_over_range"] = max(r["tv_over_range"] for r in haptic) if haptic else None
    summary["haptic_trials_tv_over_4"] = sum(r["tv_over_range"] > 4.0 for r in haptic)
    summary["max_tv_over_range_unclutched"] = max(r["tv_over_range_unclutched"] for r in haptic) if haptic else None
    summary["haptic_trials_tv_unclutched_over_4"] = sum(r["tv_over_range_unclutched"] > 4.0 for r in haptic)
    summary["max_tv_over_stroke_ranges"] = max(r["tv_over_stroke_ranges"] for r in haptic) if haptic else None
    summary["haptic_trials_tv_strokes_over_4"] = sum(r["tv_over_stroke_ranges"] > 4.0 for r in haptic)
    surpluses = [r["surplus"] for r in haptic if r["surplus"] is not None]
    summary["haptic_trials_surplus_over_0.05J"] = sum(s > 0.05 for s in surpluses)
    summary["max_surplus_haptic"] = max(surpluses) if surpluses else None
    every = [r["surplus"] for r in rows if r["surplus"] is not None]
    summary["trials_surplus_over_0.05J"] = sum(s > 0.05 for s in every)
    summary["max_surplus"] = max(every) if every else None
    with_h = [r["surplus_with_h"] for r in rows if r.get("surplus_with_h") is not None]
    summary["max_surplus_with_h"] = max(with_h) if with_h else None
    summary["trials_surplus_with_h_over_0.05J"] = sum(s > 0.05 for s in with_h)
    summary["tank_scaled_trials"] = sum(1 for r in rows if (r.get("tank_scaled_samples") or 0) > 0)
    summary["tank_withheld_total"] = float(sum(r.get("tank_withheld") or 0.0 for r in rows))
    tanks = [r["tank_min"] for r in rows if r.get("tank_min") is not None]
    summary["min_tank_energy"] = min(tanks) if tanks else None
    successes = sum(r["success"] for r in rows)
    summary["success_rate"] = successes / len(rows)
    summary["successes"] = successes
    per: dict[str, Any] = {}
    for c in CONDITIONS:
        rs = [r for r in rows if r["condition"] == c]
        if not rs:
            continue
        times = [r["completion_time"] for r in rs if r["completion_time"] is not None]
        per[c] = {"n": len(rs), "successes": sum(r["success"] for r in rs),
                  "collisions_mean": float(np.mean([r["collisions"] for r in rs])),
                  "completion_mean": float(np.mean(times)) if times else None,
                  "completion_median": float(np.median(times)) if times else None,
                  # failures enter with their duration (timeout), as the study's default analysis does
                  "time_mean_with_failures": float(np.mean([r["completion_time"] if r["completion_time"] is not None
                                                            else r["duration"] for r in rs])),
                  "max_peak_acc_ratio_a": max(r["peak_acc_ratio_a"] for r in rs),
                  "max_peak_acc_ratio_b": max(r["peak_acc_ratio_b"] for r in rs),
                  "max_free_acc_ratio_a": max(r.get("peak_acc_ratio_free_a", 0.0) for r in rs),
                  "max_free_acc_ratio_b": max(r.get("peak_acc_ratio_free_b", 0.0) for r in rs),
                  "max_hf_share": max(r["hf_share"] for r in rs),
                  "max_hf_share_unclutched": max(r["hf_share_unclutched"] for r in rs),
                  "max_tv_over_range": max(r["tv_over_range"] for r in rs),
                  "max_tv_over_range_unclutched": max(r["tv_over_range_unclutched"] for r in rs)}
    summary["per_condition"] = per
    summary["collisions_total"] = sum(r["collisions"] for r in rows)
    return summary


def _markdown(label: str, rows: list[dict[str, Any]], summary: dict[str, Any], meta: dict[str, Any]) -> str:
    s = summary
    lines = [f"# Commands report: {label}", "",
             f"{meta['subjects']} subjects x {meta['conditions']} conditions, seed {meta['seed']}, "
             f"`hsc.trial.STUDY_PARAMS`{(' with ' + ', '.join(f'{k} = {v}' for k, v in meta['overrides'].items())) if meta['overrides'] else ''}, commit `{meta['commit']}`, limits "
             f"{'from the parameters' if meta['limits_configured'] else 'not configured (fallback: the defaults introduced later)'}: "
             f"a_max A {meta['acc_a']} rad/s^2, B {meta['acc_b']} rad/s^2; jerk A {meta['jerk_a']}, B {meta['jerk_b']} rad/s^3. "
             f"Wall time {meta['wall']:.0f} s with {meta['workers']} workers. Produced by `benchmarks/report_commands.py`.",
             "", "## Targets", "",
             "| target | value | trials failing |", "|---|---|---|"]
    for arm in ("a", "b"):
        lines.append(f"| peak logged q_ddot arm {arm.upper()} <= 1.05 x limit | max ratio {_fmt(s[f'max_peak_acc_ratio_{arm}'])} "
                     f"(max {_fmt(s[f'max_peak_acc_{arm}'], '.1f')} rad/s^2; mean share of ticks above the limit "
                     f"{100 * s[f'mean_share_ticks_above_limit_{arm}']:.1f} %) | {s[f'trials_over_1.05_{arm}']} of {s['trials']} |")
        lines.append(f"| **free motion** (no impact of the arm within +-{CONTACT_WINDOW:g} s) arm {arm.upper()} <= 1.05 x limit "
                     f"| max ratio {_fmt(s[f'max_peak_acc_ratio_free_{arm}'])} | {s[f'trials_over_1.05_free_{arm}']} of "
                     f"{s['trials']} |")
        lines.append(f"| impacts only (ticks within +-{CONTACT_WINDOW:g} s of a contact starting or ending, or pushing "
                     f"on B, belt, floor, or the cube with one finger) arm {arm.upper()} | max ratio {_fmt(s.get(f'max_peak_acc_ratio_contact_{arm}'))} | "
                     f"{s.get(f'trials_over_1.05_contact_{arm}')} of {s['trials']} (physics, reported) |")
        lines.append(f"| commanded qdot: accel / jerk ratio to limit, arm {arm.upper()} | {_fmt(s[f'max_cmd_acc_ratio_{arm}'])} / "
                     f"{_fmt(s[f'max_cmd_jerk_ratio_{arm}'])} | |")
    lines += [f"| **cue power above 5 Hz <= 5 % of AC**, the operator's clutch excluded (clutched ticks and the "
              f"0.2 s fade-in bridged by a straight line; haptic) | max "
              f"{_fmt(100 * s['max_hf_share_unclutched'], '.1f')} % | {s['haptic_trials_hf_unclutched_over_5pc']} of "
              f"{s['haptic_trials']} |",
              f"| same over the whole trial, clutch steps included | max {_fmt(100 * s['max_hf_share'], '.1f')} % | "
              f"{s['haptic_trials_hf_over_5pc']} of {s['haptic_trials']} |",
              f"| **total variation of \\|f_m\\| <= 4 x range**, the operator's clutch excluded (tick pairs "
              f"unclutched and past the 0.2 s fade-in; haptic) | max {_fmt(s['max_tv_over_range_unclutched'], '.1f')} | "
              f"{s['haptic_trials_tv_unclutched_over_4']} of {s['haptic_trials']} |",
              f"| same per stroke (each unclutched stretch's TV over its own range, summed over the strokes) | max "
              f"{_fmt(s['max_tv_over_stroke_ranges'], '.1f')} | {s['haptic_trials_tv_strokes_over_4']} of "
              f"{s['haptic_trials']} |",
              f"| same over every tick, clutch steps included (not the target) | max {_fmt(s['max_tv_over_range'], '.1f')} | "
              f"{s['haptic_trials_tv_over_4']} of {s['haptic_trials']} |",
              f"| **eq 20 at the master port with the tank** (`port_surplus`) <= 0.05 J, every trial | max "
              f"{_fmt(s['max_surplus'], '.3g')} J | {s['trials_surplus_over_0.05J']} of {s['trials']} |",
              f"| **tank energy >= 0** at every tick (`tank_energy`) | min {_fmt(s['min_tank_energy'], '.3g')} J | |",
              f"| eq 20 with the storage of eq 18 (H included; contacts, B and the primary tasks change H outside "
              f"the port: not a target) | max {_fmt(s['max_surplus_with_h'], '.3g')} J | "
              f"{s['trials_surplus_with_h_over_0.05J']} of {s['trials']} |",
              f"| trials where the tank scaled the cue | {s['tank_scaled_trials']}, {s['tank_withheld_total']:.3g} J "
              f"withheld in all | |",
              "", f"Success {s['successes']} of {s['trials']} ({100 * s['success_rate']:.1f} %), "
                  f"{s['collisions_total']} A-B collision events in total.", "",
              "## Per condition", "",
              "| condition | success | collisions (mean) | completion mean / median [s] | time incl. failures [s] | "
              "peak q_ddot ratio A / B (free motion) | cue >5 Hz share max (unclutched) | TV/range max (unclutched) |", "|---|---|---|---|---|---|---|---|"]
    for c, p in s["per_condition"].items():
        lines.append(f"| {c} | {p['successes']}/{p['n']} | {p['collisions_mean']:.2f} | {_fmt(p['completion_mean'], '.1f')} / "
                     f"{_fmt(p['completion_median'], '.1f')} | {p['time_mean_with_failures']:.1f} | "
                     f"{p['max_peak_acc_ratio_a']:.2f} / {p['max_peak_acc_ratio_b']:.2f} "
                     f"({p['max_free_acc_ratio_a']:.2f} / {p['max_free_acc_ratio_b']:.2f}) | "
                     f"{100 * p['max_hf_share']:.1f} % ({100 * p['max_hf_share_unclutched']:.1f} %) | "
                     f"{p['max_tv_over_range']:.1f} "
                     f"({p['max_tv_over_range_unclutched']:.1f}) |")
    lines += ["", "## Per trial", "",
              "| cond | subj | success | time [s] | coll | peak q_ddot A [rad/s^2] (ratio) | B (ratio) | "
              "free-motion ratio A/B | cmd acc ratio A/B | cmd jerk ratio A/B | cue >5 Hz | TV/range (unclutched) | "
              "port surplus [J] | with H [J] | tank min [J] |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['subject']} | {_fmt(r['success'])} | {_fmt(r['completion_time'], '.1f')} | "
            f"{r['collisions']} | {r['peak_acc_a']:.1f} ({r['peak_acc_ratio_a']:.2f}) | {r['peak_acc_b']:.1f} "
            f"({r['peak_acc_ratio_b']:.2f}) | {_fmt(r.get('peak_acc_ratio_free_a'))}/{_fmt(r.get('peak_acc_ratio_free_b'))} | "
            f"{_fmt(r.get('peak_cmd_acc_ratio_a'))}/{_fmt(r.get('peak_cmd_acc_ratio_b'))} | "
            f"{_fmt(r.get('peak_cmd_jerk_ratio_a'))}/{_fmt(r.get('peak_cmd_jerk_ratio_b'))} | "
            f"{100 * r['hf_share']:.1f} % ({100 * r['hf_share_unclutched']:.1f} %) | {r['tv_over_range']:.1f} "
            f"({r['tv_over_range_unclutched']:.1f}; {r['tv_over_stroke_ranges']:.1f}) | "
            f"{_fmt(r['surplus'], '.3g') if r['surplus'] is not None else '<= 0.05'} | "
            f"{_fmt(r.get('surplus_with_h'), '.3g')} | {_fmt(r.get('tank_min'), '.3g')} |")
    lines.append("")
    return "\n".join(lines)


def _figures(label: str, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    grid = np.arange(0.0, 50.0 + 1e-9, 0.25)
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for c, color in zip(HAPTIC, ("tab:red", "tab:orange", "tab:blue", "tab:cyan"), strict=True):
        spectra = np.array([r["spectrum"] for r in rows if r["condition"] == c])
        if spectra.size:
            ax.semilogy(grid, spectra.mean(axis=0) + 1e-12, color=color, label=f"{c} (mean of {len(spectra)})")
    shr0 = [r for r in rows if r["condition"] == "SHR" and r["subject"] == 0]
    if shr0:
        ax.semilogy(grid, np.asarray(shr0[0]["spectrum"]) + 1e-12, color="k", lw=0.8, label="SHR subject 0")
    ax.axvline(HIGH_FREQUENCY, color="grey", ls="--")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("share of the cue's AC power per 0.25 Hz")
    ax.set_title(f"Cue spectrum (translational f_m), {label}")
    ax.legend(fontsize=8)
    path = out / f"commands-{label}-spectrum.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), constrained_layout=True, sharey=True)
    centres = np.sqrt(HIST_EDGES[1:] * np.maximum(HIST_EDGES[:-1], 0.05))
    for ax, arm in zip(axes, ("a", "b"), strict=True):
        counts = np.sum([r[f"hist_acc_{arm}"] for r in rows], axis=0)
        ax.bar(centres, counts, width=np.diff(HIST_EDGES), align="center", color="tab:blue", alpha=0.8)
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_yscale("log")
        ax.axvline(7.5, color="tab:red", ls="--", label="7.5 rad/s^2 (base joints' limit)")
        ax.axvline(15.0, color="tab:orange", ls="--", label="15 rad/s^2 (wrist limit)")
        ax.set_xlabel(f"|q_ddot| arm {arm.upper()} [rad/s^2] (all joints, ticks, trials)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("count")
    fig.suptitle(f"Logged joint accelerations, finite differences at 100 Hz, {label}")
    path = out / f"commands-{label}-qddot.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)

    if shr0 and "trace" in shr0[0]:
        tr = shr0[0]["trace"]
        t = np.asarray(tr["t"])
        f = np.asarray(tr["f_m"]).reshape(-1, 3)
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, constrained_layout=True)
        for k, name in enumerate("xyz"):
            top.plot(t, f[:, k], label=f"f_{name}")
        top.plot(t, np.linalg.norm(f, axis=1), "k", lw=1.2, label="|f_m|")
        top.set_ylabel("cue [N]")
        top.legend(fontsize=8, ncol=4)
        top.axvspan(9.0, 9.7, color="grey", alpha=0.15)
        bottom.plot(t, tr["d_min"], color="tab:blue", label="d_min [m]")
        bottom.set_ylabel("d_min [m]", color="tab:blue")
        b2 = bottom.twinx()
        b2.plot(t, tr["speed_b"], color="tab:green", label="|v_B| [m/s]")
        b2.set_ylabel("|v_B| [m/s]", color="tab:green")
        bottom.set_xlabel("t [s]")
        bottom.axvspan(9.0, 9.7, color="grey", alpha=0.15)
        fig.suptitle(f"SHR, subject 0, seed 0: cue around the former limit cycle (9.0-9.7 s), {label}")
        path = out / f"commands-{label}-trace.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--label", default="after", help="name of this run (before / after)")
    parser.add_argument("--subjects", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=120.0, help="simulated seconds per trial")
    parser.add_argument("--conditions", default=",".join(CONDITIONS))
    parser.add_argument("--commit", default=None, help="commit to name in the report (default: this repository's HEAD)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter of STUDY_PARAMS, e.g. control.stiffness_bound=false (repeatable)")
    parser.add_argument("--out", default="docs", help="folder of the markdown/JSON; figures go to OUT/figures")
    args = parser.parse_args()

    import subprocess

    import hsc
    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    conditions = [c for c in args.conditions.split(",") if c]
    overrides: dict[str, Any] = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = json.loads(value)
    jobs = [(c, s, args.seed, args.timeout, overrides) for s in range(args.subjects) for c in conditions]
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(_trial, jobs))
    wall = time.perf_counter() - start
    commit = args.commit
    if commit is None:
        try:
            commit = subprocess.run(["git", "-C", str(Path(__file__).resolve().parent), "rev-parse", "--short", "HEAD"],
                                    capture_output=True, text=True, check=False).stdout.strip() or "?"
        except OSError:
            commit = "?"
    limits = _limits(_params(overrides))
    meta = {"overrides": overrides, "label": args.label, "subjects": args.subjects, "conditions": len(conditions), "seed": args.seed, "workers": args.workers, "wall": wall,
            "commit": commit, "version": hsc.__version__, "limits_configured": bool(limits["configured"]),
            "acc_a": limits["acc_a"].tolist(), "acc_b": limits["acc_b"].tolist(),
            "jerk_a": limits["jerk_a"].tolist(), "jerk_b": limits["jerk_b"].tolist()}
    summary = _summary(rows)
    text = _markdown(args.label, rows, summary, meta)
    (out / f"commands-report-{args.label}.md").write_text(text)
    slim = [{k: v for k, v in r.items() if k not in ("spectrum", "hist_acc_a", "hist_acc_b", "trace")} for r in rows]
    (out / f"commands-report-{args.label}.json").write_text(
        json.dumps({"meta": meta, "summary": summary, "trials": slim}, indent=1, default=float) + "\n")
    figures = _figures(args.label, rows, out / "figures")
    print(text.split("## Per trial")[0])
    print("figures:", ", ".join(str(p) for p in figures))


if __name__ == "__main__":
    main()
