"""Every failed trial of a study, explained: which joint at which limit, collisions, loops of task
phases, singularity, the phase it timed out in (hsc.study.failures; docs/control.md, "Every failed trial").

    python tools/explain_failures.py DIR [--population paper] [--subjects 15] [--seed 0] [--workers 2]

Runs (or resumes) ``hsc study --population P --subjects N --seed S --out DIR`` first when DIR holds no
finished study, then reads every trial's series from DIR/trials and prints, as markdown, one row per
failed trial and a line over all trials: the longest commanded hold at a joint limit (the operator
commanding, the controller capping or cutting that joint's motion toward the limit) and how many
trials hold one for more than 5 s.
"""

from __future__ import annotations

import argparse
import sqlite3
import subprocess
import sys
from pathlib import Path

from hsc.study.failures import HOLD_CAUSE, classify, diagnose
from hsc.system import paper_system
from hsc.trial import STUDY_PARAMS
from hsc.trial_io import read_series


def _trials(folder: Path) -> list[tuple[int, str, str, bool, str]]:
    conn = sqlite3.connect(f"file:{folder / 'study.sqlite'}?mode=ro", uri=True)
    try:
        return [(int(s), str(c), str(f), bool(v), str(r)) for s, c, f, v, r in conn.execute(
            "SELECT t.subject, t.condition, t.series_file, ms.value, mr.text FROM trials t "
            "JOIN metrics ms ON ms.trial_id = t.id AND ms.name = 'success' "
            "JOIN metrics mr ON mr.trial_id = t.id AND mr.name = 'reason' "
            "WHERE t.status = 'done' AND t.practice = 0 ORDER BY t.condition, t.subject")]
    finally:
        conn.close()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--population", default="paper")
    parser.add_argument("--subjects", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if not (args.folder / "study.sqlite").exists() or len(_trials(args.folder)) < 8 * args.subjects:
        hsc = Path(sys.executable).with_name("hsc")
        code = subprocess.call([str(hsc), "study", "--subjects", str(args.subjects), "--population", args.population,
                                "--seed", str(args.seed), "--workers", str(args.workers), "--no-progress",
                                "--out", str(args.folder)])
        if code != 0:
            print(f"explain_failures: the study in {args.folder} did not finish (exit {code})", file=sys.stderr)
            return 1
    missing = [series for _, _, series, _, _ in _trials(args.folder) if not (args.folder / "trials" / series).exists()]
    if missing:
        print(f"explain_failures: {args.folder} has no trial series for {len(missing)} trials (e.g. "
              f"trials/{missing[0]}; a stored study keeps its database only): run the study again into a new folder",
              file=sys.stderr)
        return 2
    arm = paper_system(STUDY_PARAMS).arm_a
    names = arm.joint_names
    rows, holds = [], []
    for subject, condition, series_file, success, reason in _trials(args.folder):
        d = diagnose(read_series(args.folder / "trials" / series_file), arm.q_min, arm.q_max)
        holds.append((d.hold_time, subject, condition, d.hold))
        if success:
            continue
        limits = ", ".join(f"{j + 1} ({names[j]}) {side} {time:.0f} s"
                           for j, (time, side) in sorted(d.near_limit_time.items(), key=lambda kv: -kv[1][0]))
        joint, side, start, length = d.hold
        hold = f"{joint + 1} {side}, {length:.1f} s from {start:.1f} s" if joint >= 0 else "-"
        first = f"{d.collisions} (first {d.first_collision:.1f} s)" if d.collisions else "0"
        rows.append(f"| {condition} | {subject} | {reason.removeprefix('timeout in phase ').split(' ')[0]} | "
                    f"{limits or '-'} | {hold} | {first} | {d.back_offs} | {100 * d.singular_share:.0f} % | "
                    f"{classify(d)} |")
    print(f"Study {args.folder}: {len(rows)} failed trials of {len(holds)}.\n")
    print("| condition | subject | timed out in | joints near a limit (time within 0.02 rad) | longest commanded "
          "hold at a limit | A-B collisions | back-offs | singular ticks | cause |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    longest = max(holds)
    over = [h for h in holds if h[0] > HOLD_CAUSE]
    print(f"\nLongest commanded hold at a joint limit over all trials: {longest[0]:.1f} s ({longest[2]} subject "
          f"{longest[1]}, joint {longest[3][0] + 1} {longest[3][1]}); trials above {HOLD_CAUSE:g} s: {len(over)} "
          f"({', '.join(f'{c} {s}' for _, s, c, _ in sorted(over, key=lambda h: (h[2], h[1])))}).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
