"""05 - Tuning on a small budget: a Pareto front of task time against cue roughness.

Searches the collision barrier (rho_C, alpha_C), B's null-space gain k_B2 and the matched
operator-channel gain (k_A = k_A1 = k_A2 = k_M, as the passivity of sec. III needs) with Optuna,
each point scored on virtual experts in the haptic shared-control condition SHR, minimising the
completion time and the cue's roughness (TV per stroke plus its share above 5 Hz) jointly. The
first point is the study's own parameter set. Writes the search (OUT/tune.sqlite: resumable,
readable by Optuna's dashboard), the front's parameter files (OUT/pareto/*.toml, each usable as
``hsc trial --params``) and the figure OUT/pareto.{pdf,svg,png}. Run:

    python examples/05_tune_pareto.py [OUT] [POINTS]

About 12 points x 2 trials; a few minutes on two cores.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hsc.plot_style import save_figure, style
from hsc.tune import Knob, SearchSpace, TuneConfig, run_tune
from hsc.tune.space import MATCHED_GAINS

SPACE = SearchSpace((
    Knob("cost.collision.rho", 2e-4, 2e-2, log=True),
    Knob("cost.collision.alpha", 20.0, 120.0),
    Knob("control.k_B2", 0.05, 1.0, log=True),
    Knob("matched_gain", 0.5, 2.0, log=True, targets=MATCHED_GAINS),
))


def main(out: str = "out/tune_pareto", points: int = 12, subjects: tuple[int, ...] = (0, 1),
         timeout: float = 40.0) -> dict:
    config = TuneConfig(subjects=subjects, conditions=("SHR",), mode="pareto", timeout=timeout,
                        weights={"completion_time": 1.0, "cue_roughness": 1.0})
    summary = run_tune(out, points, config, space=SPACE, workers=2)
    import optuna

    study = optuna.load_study(study_name="hsc-tune", storage=f"sqlite:///{Path(out).resolve() / 'tune.sqlite'}")
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    front = {t.number for t in study.best_trials}
    plt = style()
    fig, ax = plt.subplots(figsize=(3.4, 2.6))
    others = [t for t in done if t.number not in front]
    ax.scatter([t.values[0] for t in others], [t.values[1] for t in others], s=12, color="0.65", label="points")
    best = sorted((t for t in done if t.number in front), key=lambda t: t.values[0])
    ax.plot([t.values[0] for t in best], [t.values[1] for t in best], "o-", ms=4, color="C0", label="Pareto front")
    reference = done[0] if done and done[0].user_attrs.get("reference") else None
    if reference is not None:
        ax.scatter([reference.values[0]], [reference.values[1]], marker="*", s=60, color="C3", zorder=3,
                   label="study parameters")
    ax.set_xlabel("mean completion time [s]")
    ax.set_ylabel("cue roughness (TV per stroke + 10 x share > 5 Hz)")
    ax.legend(frameon=False)
    files = save_figure(fig, str(Path(out) / "pareto"))
    print(f"{summary.complete} points, front of {len(front)}: {', '.join(str(p) for p in summary.pareto_files)}")
    print("figure:", ", ".join(str(f) for f in files))
    return {"complete": summary.complete, "front": sorted(front), "figure": files}


if __name__ == "__main__":
    main(*(sys.argv[1:2] or []), *([int(sys.argv[2])] if len(sys.argv) > 2 else []))
