"""Every serial arm of example-robot-data, as a new user meets it: sphere model, layout init, SHR trial.

    python tools/survey_arms.py OUT.json [--trials] [--only NAME ...] [--timeout 60]

The arms are listed from the installed package (tests/vendor_robots.py, ``serial_arms``: its URDFs
whose moving joints form one chain, with the tool frame that rule picks). For each arm, one JSON
object per line in OUT.json (existing lines of an arm are kept, so a run resumes):

- ``dof``, ``spheres`` (the generated model's count), ``outside_mm`` (the largest distance of a
  sampled collision-surface point outside the spheres, over the links) and ``load_s`` (wall time of
  ``Arm.from_urdf``: mesh conversion, sphere fit, coverage);
- ``as_a`` and ``as_b``: ``"ok"`` or hsc's one-line error of ``hsc layout init`` with the arm as A
  (B the paper's Viper 650 with its camera) and as B (A the paper's Viper 850 with its gripper);
- with ``--trials``, for the arms that can be A and whose cell was written: ``hsc trial --layout
  CELL --condition SHR --subject 0 --seed 0 --timeout T`` and its ``success``, ``reason``,
  ``completion_time`` [s], ``collisions``, ``wall_s`` and, for a failed trial, the cause
  hsc.study.failures names from its series (``cause``).

``--markdown`` prints the table of docs/sphere-models.md from OUT.json.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from vendor_robots import SerialArm, robots_dir, serial_arms  # noqa: E402

from hsc.robots import ROBOTS_DIR  # noqa: E402


def _cli(argv: list[str]) -> tuple[int, str]:
    """hsc's exit code and the last line it printed to stderr."""
    from hsc.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(argv)
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    return code, (lines[-1] if lines else "")


def survey(arm: SerialArm, folder: Path, trials: bool, timeout: float) -> dict[str, object]:
    from hsc.arm import Arm
    from hsc.arm_roles import role_problem
    from hsc.errors import HscError

    row: dict[str, object] = {"arm": arm.name, "urdf": str(arm.urdf.relative_to(robots_dir() or arm.urdf.parent)),
                              "tool": arm.tool, "joints": arm.joints}
    from hsc.sphere_fit import coverage
    from hsc.spheres import spheres_from_urdf
    from hsc.urdf_model import UrdfModel

    start = time.perf_counter()
    try:  # the sphere model and its coverage from the URDF alone (an arm hsc refuses has them too)
        urdf = UrdfModel.load(arm.urdf)
        model = spheres_from_urdf(urdf).model
        report = coverage(urdf.link_shapes(), {ls.link: (ls.centres, ls.radii) for ls in model.links})
        row["spheres"] = model.count
        row["outside_mm"] = round(1000 * max((c.worst_outside for c in report.values()), default=0.0), 2)
        loaded = Arm.from_urdf(urdf, tool_frame=arm.tool, spheres=model)
    except HscError as exc:
        row.update(error=str(exc), load_s=round(time.perf_counter() - start, 1))
        return row
    row["load_s"] = round(time.perf_counter() - start, 1)
    row["dof"] = loaded.dof
    row["role_a"], row["role_b"] = role_problem(loaded, "A"), role_problem(loaded, "B")
    cell = folder / f"{arm.name}_a.toml"
    code, line = _cli(["layout", "init", "--arm-a", str(arm.urdf), "--tool-a", arm.tool, "--out", str(cell)])
    row["as_a"] = "ok" if code == 0 else line
    code, line = _cli(["layout", "init", "--arm-a", str(ROBOTS_DIR / "viper850.urdf"), "--tool-a", "gripper_tcp",
                       "--arm-b", str(arm.urdf), "--tool-b", arm.tool, "--out", str(folder / f"{arm.name}_b.toml")])
    row["as_b"] = "ok" if code == 0 else line
    if trials and row["as_a"] == "ok":
        row.update(trial(cell, folder / f"{arm.name}_trial", timeout))
    return row


def trial(cell: Path, out: Path, timeout: float) -> dict[str, object]:
    from hsc.layout import load_layout
    from hsc.study.failures import classify, diagnose
    from hsc.system import system_from_layout
    from hsc.trial_io import SERIES_FILE, read_series

    start = time.perf_counter()
    code, line = _cli(["trial", "--layout", str(cell), "--condition", "SHR", "--subject", "0", "--seed", "0",
                       "--out", str(out), "--timeout", str(timeout)])
    wall = round(time.perf_counter() - start, 1)
    if not (out / "metrics.json").is_file():
        return {"trial": line or f"exit {code}", "wall_s": wall}
    m = json.loads((out / "metrics.json").read_text())
    result: dict[str, object] = {"trial": "success" if m["success"] else "failed", "reason": m["reason"],
                                 "completion_time": m["completion_time"], "collisions": m["collisions"],
                                 "wall_s": wall}
    if not m["success"]:
        arm_a = system_from_layout(load_layout(cell)).arm_a
        result["cause"] = classify(diagnose(read_series(out / SERIES_FILE), arm_a.q_min, arm_a.q_max))
    return result


def markdown(rows: list[dict[str, object]]) -> str:
    def short(text: object) -> str:
        if text == "ok":
            return "ok"
        s = str(text)
        for key in ("cannot be arm A", "cannot be arm B", "no starting cell", "limit velocity", "IK for"):
            if key in s:
                return "refused: " + s[s.index(key):].split(";")[0].split(" (")[0]
        return "refused: " + s.split(": ")[-1]

    head = ["| arm (URDF) | tool frame | DoF | spheres | worst outside [mm] | layout init as A | as B | SHR trial "
            "(subject 0, seed 0) | wall time [s] |", "|---|---|---|---|---|---|---|---|---|"]
    lines = []
    for r in rows:
        if "error" in r:
            why = str(r["error"]).split(".urdf", 1)[-1].lstrip(": ")
            spheres, outside = r.get("spheres", "-"), r.get("outside_mm")
            lines.append(f"| {r['urdf']} | {r['tool']} | {r['joints']} | {spheres} | "
                         f"{'-' if outside is None else format(outside, '.1f')} | refused: {why} | refused: {why} | "
                         f"not run | {r['load_s']} |")
            continue
        if "trial" in r:
            if r["trial"] == "success":
                t = "success after {:.1f} s".format(r["completion_time"])
            elif r["trial"] == "failed":
                t = f"failed: {r.get('cause', r.get('reason'))} ({r.get('reason')})"
            else:
                t = str(r["trial"])
            wall = f"{r['load_s']} + {r['wall_s']}"
        else:
            t, wall = ("not run (fewer than 6 joints)" if r["dof"] < 6 else "not run"), f"{r['load_s']}"
        lines.append(f"| {r['urdf']} | {r['tool']} | {r['dof']} | {r['spheres']} | {r['outside_mm']:.1f} | "
                     f"{short(r['as_a'])} | {short(r['as_b'])} | {t} | {wall} |")
    return "\n".join(head + lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path)
    parser.add_argument("--trials", action="store_true")
    parser.add_argument("--only", nargs="*", default=None)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    done = {}
    if args.out.is_file():
        done = {r["arm"]: r for r in map(json.loads, args.out.read_text().splitlines()) if r}
    if args.markdown:
        order = [a.name for a in serial_arms()]
        print(markdown([done[n] for n in order if n in done]))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        for arm in serial_arms():
            if (args.only and arm.name not in args.only) or (arm.name in done and not args.only):
                continue
            row = survey(arm, Path(tmp), args.trials, args.timeout)
            done[arm.name] = row
            print(json.dumps(row), flush=True)
            args.out.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
