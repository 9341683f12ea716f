"""``hsc study``: a virtual user study run or resumed, and real participants' data imported
(``hsc study import``, ``hsc study questionnaire``)."""

from __future__ import annotations

import argparse
import sys

from hsc.cli.common import PARAMS_HELP, autonomy_levels
from hsc.operator.population import POPULATION_TRIAL_FN, POPULATIONS
from hsc.outputs import check_out_folder
from hsc.param_sets import resolve_params

EXAMPLES: dict[str, tuple[str, ...]] = {
    "study": ("hsc study --subjects 15 --out out/study --workers 2",
              "hsc study --subjects 10 --out out/levels --autonomy pointing,pointing+roll",
              "hsc study import out/real trials.csv"),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc study`` with its ``import`` and ``questionnaire``."""
    study = sub.add_parser("study", help="run or resume a virtual user study (sec. IV); `hsc study import DIR CSV` "
                           "adds real participants", description="Run N simulated subjects through the eight "
                           "conditions into a study folder; re-running the same command resumes it.")
    study.add_argument("--subjects", type=int, help="number of simulated participants")
    study.add_argument("--out", help="study folder (created, or resumed when it exists)")
    study.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    study.add_argument("--executor", choices=("local", "ray", "serial"), default="local",
                       help="local processes (default), Ray tasks, or serial in this process")
    study.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    study.add_argument("--workers", type=int, help="parallel trials (default: all cores)")
    study.add_argument("--practice", action="store_true", help="one practice trial per subject (not analysed)")
    study.add_argument("--seed-scheme", choices=("population", "per_trial"), default="population",
                       help="seed given to each trial: the study seed (default; run_trial derives the trial's "
                       "noise from seed, subject, condition) or a per-trial hash")
    study.add_argument("--timeout", type=float, default=120.0, help="simulated seconds per trial before giving up")
    study.add_argument("--params", metavar="SET|FILE", help=PARAMS_HELP)
    study.add_argument("--layout", help="scene layout TOML (default: the paper scene)")
    study.add_argument("--autonomy", type=autonomy_levels, metavar="LEVEL[,LEVEL...]",
                       help="autonomy level(s) of arm A near the object: several run each S condition once per "
                       "level and each T condition once (docs/study.md); default: the parameter set's level")
    study.add_argument("--no-progress", action="store_true", help="no progress bar")
    study.add_argument("--max-trials", type=int, default=100_000,
                       help="refuse to plan more trials than this (default 100000)")
    study.add_argument("--population", choices=POPULATIONS, default="expert",
                       help="skill of the simulated participants: expert (default), novice, or paper (4 experts "
                       "in 15, the others novices); docs/human-model.md")
    study.add_argument("--vision", choices=("truth", "ideal", "tag", "blob", "tag+a"), default="truth",
                       help="B's target in every trial: truth (default) or B's camera (hsc trial --vision); "
                       "tag+a: A's object perceived too (hsc trial --vision tag --perceive-a)")
    study.add_argument("--plan", metavar="FILE", help="analysis plan the new folder fixes before any trial "
                       "(default: the shipped plan; docs/study.md, \"The analysis plan\")")
    study.add_argument("--trial-fn", default=None, help=argparse.SUPPRESS)  # module:function, for tests
    study_sub = study.add_subparsers(dest="study_command", metavar="{import,questionnaire}")
    study_q = study_sub.add_parser("questionnaire", help="store real participants' questionnaire (effectiveness, "
                                   "preference, NASA-TLX) in an imported study folder (format: docs/study.md)")
    study_q.add_argument("dir", help="study folder with the participants' imported trials")
    study_q.add_argument("csv", help="CSV file, one line per subject and condition")
    study_import = study_sub.add_parser("import", help="import real participants' trials and ratings from a CSV "
                                        "file (format: docs/study.md)")
    study_import.add_argument("dir", help="study folder (created when new)")
    study_import.add_argument("csv", nargs="?", help="CSV file, one line per trial (without it: only create the "
                              "folder with its analysis plan, before the first participant)")
    study_import.add_argument("--plan", dest="import_plan", metavar="FILE", help="analysis plan of a new folder "
                              "(default: the shipped plan)")
    study_import.add_argument("--rating-range", type=float, nargs=2, default=(1.0, 22.0), metavar=("LOW", "HIGH"),
                              help="allowed range of the effectiveness rating (default 1 22)")
    study.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.study_command == "import":
        return run_import(args)
    if args.study_command == "questionnaire":
        return run_questionnaire(args)
    from hsc.study.runner import StudyInterrupted, run_study

    missing = [flag for flag, value in (("--subjects", args.subjects), ("--out", args.out)) if value is None]
    if missing:
        print(f"hsc study: error: {' and '.join(missing)} required (or use `hsc study import DIR CSV`)",
              file=sys.stderr)
        return 2
    if args.trial_fn and args.population != "expert":
        print("hsc study: error: --population and --trial-fn exclude each other", file=sys.stderr)
        return 2
    check_out_folder(args.out)
    from hsc.study.plan import load_plan

    plan = load_plan(args.plan) if args.plan is not None else None  # checked before anything is made
    params, param_set = resolve_params(args.params)
    levels = "" if args.autonomy is None else f"; autonomy {', '.join(args.autonomy)}" + (
        " (each S condition per level, each T condition once)" if len(args.autonomy) > 1 else "")
    print(f"hsc study: parameters {param_set}{levels}")
    try:
        summary = run_study(args.out, args.subjects, seed=args.seed, params=params, practice=args.practice,
                            executor=args.executor, workers=args.workers, address=args.address,
                            trial_fn=args.trial_fn or vision_trial_fn(args.vision, args.population)
                            or POPULATION_TRIAL_FN[args.population],
                            timeout=args.timeout, layout=args.layout,
                            seed_scheme=args.seed_scheme, progress=not args.no_progress,
                            max_trials=args.max_trials, autonomy=args.autonomy, plan=plan)
    except StudyInterrupted as exc:
        print(f"hsc study: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("hsc study: interrupted; the finished trials are stored, run the same command again to resume",
              file=sys.stderr)
        return 130
    cleaned = {k: v for k, v in summary.recovered.items() if v}
    if cleaned:
        print(f"recovered the folder after an interruption: {cleaned}")
    print(f"study {summary.folder}: {summary.done}/{summary.total} trials done ({summary.ran} run now, "
          f"{summary.already_done} done before), {summary.failed} failed; {summary.wall_time:.1f} s with "
          f"{summary.workers} {summary.executor} worker{'s' if summary.workers != 1 else ''}")
    for line in summary.failures[:20]:
        print(f"  failed: {line}")
    if not summary.complete:
        print("  run the same command again to retry the trials that are not done")
        return 1
    print(f"  next: hsc analyze {summary.folder}")
    return 0


def vision_trial_fn(vision: str, population: str) -> str | None:
    """The study's trial function for B's vision and the population (None: ground truth)."""
    if vision == "truth":
        return None
    from hsc.perception.study import trial_function

    return trial_function(vision, population)


def run_questionnaire(args: argparse.Namespace) -> int:
    from hsc.study.questionnaire import import_questionnaire

    summary = import_questionnaire(args.dir, args.csv)
    print(f"stored the questionnaire of {summary.subjects} subjects ({summary.rows} rows) in {summary.folder}")
    return 0


def run_import(args: argparse.Namespace) -> int:
    from hsc.study.importer import create_imported_folder, import_csv
    from hsc.study.plan import PLAN_FILE, load_plan

    check_out_folder(args.dir, "study folder")
    plan = load_plan(args.import_plan) if args.import_plan is not None else None
    if args.csv is None:
        folder = create_imported_folder(args.dir, plan)
        print(f"study folder {folder} for real participants, analysis plan fixed ({PLAN_FILE}); import their trials "
              f"with `hsc study import {folder} CSV`")
        return 0
    summary = import_csv(args.dir, args.csv, rating_range=tuple(args.rating_range), plan=plan)
    print(f"imported {summary.trials} trials and {summary.ratings} ratings into {summary.folder}"
          + (f" (new subjects: {', '.join(summary.new_subjects)})" if summary.new_subjects else ""))
    return 0
