"""``hsc tune``: search the parameters with Optuna over virtual participants, then validate the
tuned set on held-out ones (docs/tuning.md)."""

from __future__ import annotations

import argparse
import sys

from hsc.cli.common import PARAMS_HELP, autonomy_levels
from hsc.operator.population import POPULATIONS
from hsc.outputs import check_out_folder
from hsc.param_sets import resolve_params

EXAMPLES: dict[str, tuple[str, ...]] = {
    "tune": ("hsc tune out/tune --points 60 --subjects 0-3 --conditions SHR,THR",
             "hsc tune out/tune --points 40 --mode pareto --weights completion_time=1,cue_roughness=1"),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    tune = sub.add_parser("tune", help="search the cost parameters and gains over virtual participants (Optuna); "
                          "resumable", description="Score each candidate parameter set by simulated trials, let "
                          "Optuna propose the next, write the best as a parameter file, then compare it with the "
                          "base set on held-out participants. Re-running the same command resumes the search.")
    tune.add_argument("out", help="search folder (created, or resumed when it exists)")
    tune.add_argument("--points", type=int, default=50, help="parameter sets to evaluate in all (default 50)")
    tune.add_argument("--params", metavar="SET|FILE", help="base set, the search's first point: " + PARAMS_HELP)
    tune.add_argument("--space", metavar="FILE", help="knobs TOML (default: barrier shapes, B's gains, the matched "
                      "operator gain; docs/tuning.md)")
    tune.add_argument("--autonomy-levels", type=autonomy_levels, metavar="LEVEL,LEVEL[,...]",
                      help="also search the autonomy level of arm A near the object among these (a categorical knob "
                      "over control.autonomy, added to the default space or --space)")
    tune.add_argument("--free-gains", action="store_true", help="search k_A, k_A1, k_A2 and k_M separately (the "
                      "passivity relations of sec. III are then not kept); only with the default space")
    tune.add_argument("--population", choices=POPULATIONS, default="expert", help="simulated participants")
    tune.add_argument("--subjects", default="0-3", help="subjects of the search, e.g. 0-3 or 0,2,5 (default 0-3)")
    tune.add_argument("--conditions", default="SHR,THR", help="conditions of the search (default SHR,THR)")
    tune.add_argument("--seed", type=int, default=0, help="population seed of the search (default 0)")
    tune.add_argument("--timeout", type=float, default=60.0, help="simulated seconds per trial (default 60)")
    tune.add_argument("--physics-hz", type=float, default=None, metavar="HZ",
                      help="physics rate of the search's trials (default 1000; 500 for a faster, coarser search; the "
                      "final validation always runs at 1000; docs/simulation.md)")
    tune.add_argument("--mode", choices=("weighted", "pareto"), default="weighted",
                      help="one weighted score (default) or the Pareto front of the weighted objectives")
    tune.add_argument("--weights", help="NAME=W,... over completion_time, collisions, cue_roughness, peak_force, "
                      "path_length (default 1, 1, 0.5, 0.25, 0.25)")
    tune.add_argument("--sampler-seed", type=int, default=0, help="seed of Optuna's sampler (default 0)")
    tune.add_argument("--executor", choices=("local", "ray", "serial"), default="local",
                      help="local processes (default), Ray tasks, or serial in this process")
    tune.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    tune.add_argument("--workers", type=int, help="parallel trials (default: all cores)")
    tune.add_argument("--validate-subjects", type=int, default=8,
                      help="held-out participants for the final comparison (default 8; 0: none)")
    tune.add_argument("--validate-seed", type=int, default=1000, help="their population seed (default 1000)")
    tune.add_argument("--trial-fn", default=None, help=argparse.SUPPRESS)  # module:function, for tests
    tune.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hsc.conditions import Condition
    from hsc.sim.config import SimRates
    from hsc.study.pool import StudyInterrupted
    from hsc.tune import TuneConfig, autonomy_knob, default_space, load_space, run_tune
    from hsc.tune.objectives import DEFAULT_WEIGHTS
    from hsc.tune.search import parse_weights, subjects_from

    if args.space and args.free_gains:
        print("hsc tune: error: --free-gains applies to the default space; write the gains into --space FILE",
              file=sys.stderr)
        return 2
    if args.validate_subjects < 0:
        print("hsc tune: error: --validate-subjects must be >= 0", file=sys.stderr)
        return 2
    check_out_folder(args.out, "search folder")
    base, label = resolve_params(args.params)
    space = load_space(args.space) if args.space else default_space(free_gains=args.free_gains)
    if args.autonomy_levels is not None:
        space = space.with_knob(autonomy_knob(args.autonomy_levels))
    config = TuneConfig(subjects=subjects_from(args.subjects), conditions=tuple(
        c.strip() for c in args.conditions.split(",") if c.strip()), population=args.population, seed=args.seed,
        timeout=args.timeout, mode=args.mode, weights=parse_weights(args.weights) if args.weights else
        dict(DEFAULT_WEIGHTS), sampler_seed=args.sampler_seed, trial_fn_override=args.trial_fn)
    if args.autonomy_levels is not None and not any(Condition.parse(c).shared_control for c in config.conditions):
        print("hsc tune: warning: the autonomy level acts only under shared control, and --conditions has no S "
              "condition; the level cannot change a score", file=sys.stderr)
    # --physics-hz is the opt-in to coarse physics; the validation below runs at the default rates
    rates = None if args.physics_hz is None else SimRates(physics_hz=args.physics_hz, allow_coarse_physics=True)
    print(f"hsc tune: base parameters {label}; {len(space.knobs)} knobs, {len(config.subjects)} subjects x "
          f"{len(config.conditions)} conditions per point, objectives {', '.join(config.objectives)} ({config.mode})"
          + ("" if rates is None else f"; physics {rates.physics_hz:g} Hz"))
    try:
        summary = run_tune(args.out, args.points, config, space=space, base=base, executor=args.executor,
                           workers=args.workers, address=args.address, rates=rates)
    except StudyInterrupted as exc:
        print(f"hsc tune: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("hsc tune: interrupted; the finished points are stored, run the same command again to resume",
              file=sys.stderr)
        return 130
    if summary.recovered:
        print(f"marked {summary.recovered} point(s) left running by an interrupted run as failed")
    print(f"search {summary.folder}: {summary.complete} points complete ({summary.ran} run now), "
          f"{summary.failed} failed")
    if summary.best_file is None or summary.best_values is None:
        print("  no point completed; nothing to write", file=sys.stderr)
        return 1
    chosen = "".join(f", {k} {v}" for k, v in summary.best_choices.items())
    print(f"  best: {', '.join(f'{k} {v:.4g}' for k, v in summary.best_values.items())}{chosen} -> "
          f"{summary.best_file}")
    if summary.pareto_files:
        print(f"  Pareto front: {len(summary.pareto_files)} points in {summary.folder / 'pareto'}")
    if args.validate_subjects:
        from hsc.params import SystemParams
        from hsc.tune.validate import validate

        print(f"validating on {args.validate_subjects} held-out subjects (seed {args.validate_seed}), tuned and "
              "base sets, all eight conditions, default rates")
        validate(args.out, SystemParams.load(summary.best_file), base, subjects=args.validate_subjects,
                 seed=args.validate_seed, trial_fn=config.trial_fn, executor=args.executor, workers=args.workers,
                 address=args.address, progress=True)
        report = summary.folder / "validation" / "report.md"
        print(report.read_text().split("\n\nRepeated-measures")[0])
        print(f"  full report: {report}")
    return 0
