"""``hsc analyze`` and ``hsc export``: a study folder's statistics, report and figure, and its
tidy tables."""

from __future__ import annotations

import argparse

from hsc.outputs import check_out_folder

EXAMPLES: dict[str, tuple[str, ...]] = {
    "analyze": ("hsc analyze out/study", "hsc analyze out/study --out out/report",
                "hsc analyze out/study --replace-plan new-plan.toml --plan-change-reason \"...\""),
    "export": ("hsc export out/study", "hsc export out/study --format parquet --ticks --out out/tables"),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc analyze`` and ``hsc export``."""
    analyze = sub.add_parser("analyze", help="statistics, report.md, stats.json and Fig. 5 of a study folder, as "
                             "its analysis plan declares", description="Analyse a study folder as its analysis plan "
                             "(analysis-plan.toml, fixed when the folder was made) declares: the declared primary "
                             "tests under both failed-trial rules first, then the secondary and exploratory analyses.")
    analyze.add_argument("dir", help="study folder")
    analyze.add_argument("--out", help="where to write the report (default: the study folder)")
    analyze.add_argument("--replace-plan", metavar="FILE", help="replace the folder's analysis plan by FILE first; "
                         "recorded in the database and the report, and needs --plan-change-reason")
    analyze.add_argument("--plan-change-reason", metavar="TEXT", help="why the plan is replaced (with --replace-plan)")
    analyze.set_defaults(func=run_analyze)
    export = sub.add_parser("export", help="a study folder as tidy tables: one row per trial (and per tick)")
    export.add_argument("dir", help="study folder")
    export.add_argument("--format", choices=("csv", "parquet"), default="csv", help="file format (default csv)")
    export.add_argument("--out", help="folder to write trials.FORMAT (and ticks.FORMAT) into (default DIR/export)")
    export.add_argument("--ticks", action="store_true", help="also write every trial's time series, one row per tick")
    export.add_argument("--practice", action="store_true", help="include the practice trials")
    export.set_defaults(func=run_export)


def run_analyze(args: argparse.Namespace) -> int:
    from hsc.study.report import analyze_folder

    if args.out is not None:
        check_out_folder(args.out)
    written = analyze_folder(args.dir, args.out, replace_plan=args.replace_plan,
                             plan_change_reason=args.plan_change_reason)
    for kind, path in written.items():
        print(f"  {kind:6s} {path}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    from hsc.study.export import export_study

    if args.out is not None:
        check_out_folder(args.out)
    written = export_study(args.dir, args.out, fmt=args.format, ticks=args.ticks, include_practice=args.practice)
    for kind, path in written.items():
        print(f"  {kind:6s} {path}")
    return 0
