"""hsc tune: the search space, the objectives, the Optuna search (finding a known minimum, Pareto
fronts, resume after SIGKILL, Ray), the parameter file it writes and the validation report."""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("optuna")

from hsc.errors import InvalidParameter  # noqa: E402
from hsc.params import SystemParams  # noqa: E402
from hsc.trial import STUDY_PARAMS  # noqa: E402
from hsc.tune import Knob, SearchSpace, TuneConfig, default_space, load_space, run_tune  # noqa: E402
from hsc.tune.objectives import TrialRecord, evaluate, weighted_score  # noqa: E402
from hsc.tune.search import TuneFolderError, parse_weights, subjects_from  # noqa: E402
from hsc.tune.space import MATCHED_GAINS  # noqa: E402
from hsc.tune.validate import compare_frames  # noqa: E402

TESTS = Path(__file__).resolve().parent
BOWL = "tune_standin:bowl_trial"
BOWL_SPACE = SearchSpace((Knob("cost.collision.rho", 1e-4, 2e-2, log=True), Knob("control.k_B2", 0.05, 1.0)))


@pytest.fixture
def bowl(monkeypatch):
    """The test double importable by the workers (its config names it: trial_fn_override=BOWL)."""
    monkeypatch.syspath_prepend(str(TESTS))


# ------------------------------------------------------------------------------------------ the space


def test_knobs_stay_inside_the_valid_ranges_and_tie_the_passivity_gains():
    with pytest.raises(InvalidParameter, match=r"valid range of cost.collision.rho, \[1e-06, 1.0\]"):
        Knob("cost.collision.rho", 1e-3, 5.0)
    with pytest.raises(InvalidParameter, match="log-uniform knob needs low > 0"):
        Knob("control.k_B2", 0.0, 1.0, log=True)
    with pytest.raises(InvalidParameter, match="not a tunable parameter"):
        Knob("control.no_such_gain", 0.1, 1.0)
    with pytest.raises(InvalidParameter, match="set by more than one knob: control.k_M"):
        SearchSpace((Knob("matched", 0.5, 2.0, targets=MATCHED_GAINS), Knob("control.k_M", 0.5, 2.0)))
    space = default_space()
    point = space.point_of(STUDY_PARAMS)
    assert point["cost.collision.rho"] == STUDY_PARAMS.cost.collision.rho and point["matched_gain"] == 1.0
    point["matched_gain"] = 1.7
    tuned = space.apply(STUDY_PARAMS, point)
    c = tuned.control
    assert c.k_A == c.k_A1 == c.k_A2 == c.k_M == 1.7  # k_M = k_A (eq 15), = k_A2 (near), = k_A1 (far)
    assert {k.name for k in default_space(free_gains=True).knobs} >= set(MATCHED_GAINS)


def test_a_space_from_toml(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text(textwrap.dedent("""
        [knobs."cost.collision.rho"]
        low = 2e-4
        high = 2e-2
        log = true
        [knobs.gain]
        low = 0.5
        high = 2.0
        targets = ["control.k_A", "control.k_A1", "control.k_A2", "control.k_M"]
    """))
    space = load_space(path)
    assert [k.name for k in space.knobs] == ["cost.collision.rho", "gain"] and space.knobs[0].log
    assert space.overrides({"cost.collision.rho": 0.001, "gain": 1.5})["control.k_A1"] == 1.5
    path.write_text('[knobs."cost.collision.rho"]\nlow = 1e-3\nhigh = 2e-2\nstep = 3\n')
    with pytest.raises(InvalidParameter, match="unknown keys step"):
        load_space(path)


# ------------------------------------------------------------------------------------------ objectives


def _record(condition, completion, success=True, collisions=0, cue=None, timeout=60.0):
    return TrialRecord(condition, 0, {"success": success, "completion_time": completion if success else None,
                                      "collisions": collisions, "peak_force": 4.0, "path_length": 1.0}, timeout, cue)


def test_objectives_count_failures_at_the_timeout_and_score_against_the_reference():
    records = [_record("SHR", 10.0, cue={"tv_per_stroke": 1.5, "hf_share": 0.02}),
               _record("T", None, success=False, collisions=2, timeout=60.0)]
    values = evaluate(records, ["completion_time", "collisions", "cue_roughness", "peak_force"])
    assert values["completion_time"] == pytest.approx((10.0 + 60.0) / 2)
    assert values["collisions"] == pytest.approx(1.0)
    assert values["cue_roughness"] == pytest.approx(1.5 + 10.0 * 0.02)  # the haptic trial only
    assert values["peak_force"] == pytest.approx(4.0)  # haptic trials only
    weights = {"completion_time": 2.0, "collisions": 1.0}
    assert weighted_score(values, values, weights) == pytest.approx(3.0)  # the reference scores sum(w)
    half = dict(values, completion_time=values["completion_time"] / 2)
    assert weighted_score(half, values, weights) == pytest.approx(2.0)
    assert parse_weights("completion_time=1, collisions=0.5") == {"completion_time": 1.0, "collisions": 0.5}
    with pytest.raises(InvalidParameter, match="unknown objectives speed"):
        parse_weights("speed=1")
    assert subjects_from("0-2,5") == (0, 1, 2, 5)


# ------------------------------------------------------------------------------------------ the search


def test_the_search_finds_the_known_minimum_and_writes_a_parameter_file(tmp_path, bowl):
    config = TuneConfig(subjects=(0, 1), conditions=("SHR",), weights={"completion_time": 1.0}, sampler_seed=3,
                        trial_fn_override=BOWL)
    summary = run_tune(tmp_path / "t", 30, config, space=BOWL_SPACE, executor="serial")
    assert summary.complete == 30 and summary.failed == 0
    assert summary.best_values["completion_time"] < 10.3  # the base set scores 12.17
    best = SystemParams.load(summary.best_file)
    assert abs(math.log10(best.cost.collision.rho / 1e-3)) < 0.25 and abs(best.control.k_B2 - 0.5) < 0.1
    # the file is the base set with the knobs changed, nothing else
    assert best.with_overrides({"cost.collision.rho": STUDY_PARAMS.cost.collision.rho,
                                "control.k_B2": STUDY_PARAMS.control.k_B2}) == STUDY_PARAMS
    points = pd.read_csv(tmp_path / "t" / "points.csv")
    assert len(points) == 30 and points.loc[0, "user_attrs_reference"]
    assert points.loc[0, "params_cost.collision.rho"] == STUDY_PARAMS.cost.collision.rho  # the base set first
    assert points.loc[0, "user_attrs_completion_time"] == pytest.approx(12.17 + 0.005, abs=0.01)
    # more points resume the same search; other settings are refused
    again = run_tune(tmp_path / "t", 32, config, space=BOWL_SPACE, executor="serial")
    assert again.complete == 32 and again.ran == 2
    with pytest.raises(TuneFolderError, match="other settings"):
        run_tune(tmp_path / "t", 33, TuneConfig(subjects=(0,), conditions=("SHR",), trial_fn_override=BOWL),
                 space=BOWL_SPACE, executor="serial")


def test_pareto_mode_writes_the_front(tmp_path, bowl):
    config = TuneConfig(subjects=(0,), conditions=("T",), mode="pareto",
                        weights={"completion_time": 1.0, "path_length": 1.0}, sampler_seed=1, trial_fn_override=BOWL)
    space = SearchSpace((Knob("cost.collision.rho", 1e-4, 1e-1, log=True),))
    summary = run_tune(tmp_path / "p", 20, config, space=space, executor="serial")
    assert len(summary.pareto_files) >= 3
    front = [SystemParams.load(p).cost.collision.rho for p in summary.pareto_files]
    # the two objectives conflict exactly between their minima, 1e-3 and 1e-2 J m: the front lies there
    assert all(8e-4 <= rho <= 1.25e-2 for rho in front), front
    assert summary.best_file.is_file()


def _states(db: Path) -> dict[str, int]:
    try:
        with sqlite3.connect(db) as con:
            return dict(con.execute("SELECT state, COUNT(*) FROM trials GROUP BY state").fetchall())
    except sqlite3.OperationalError:  # the search is still creating its tables
        return {}


def test_a_killed_search_resumes_to_the_asked_number_of_points(tmp_path):
    out = tmp_path / "k"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(TESTS)!r})
        from hsc.tune import search
        from hsc.tune.space import Knob, SearchSpace
        if __name__ == "__main__":
            space = SearchSpace((Knob("cost.collision.rho", 1e-4, 2e-2, log=True), Knob("control.k_B2", 0.05, 1.0)))
            config = search.TuneConfig(subjects=(0,), conditions=("SHR",), weights={{"completion_time": 1.0}},
                                       trial_fn_override={BOWL!r})
            s = search.run_tune({str(out)!r}, 14, config, space=space, workers=2)
            print("complete", s.complete, "recovered", s.recovered, "ran", s.ran)
    """)
    (tmp_path / "run.py").write_text(script)
    env = dict(os.environ, HSC_TUNE_STANDIN_DELAY="0.4")
    proc = subprocess.Popen([sys.executable, str(tmp_path / "run.py")], env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    db = out / "tune.sqlite"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # kill once some points are done and others are running
        states = _states(db) if db.exists() else {}
        if states.get("COMPLETE", 0) >= 3 and states.get("RUNNING", 0) >= 1:
            break
        time.sleep(0.05)
    else:
        proc.kill()
        pytest.fail(f"the search never got going: {proc.communicate()}")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)
    killed = _states(db)
    assert killed.get("RUNNING", 0) >= 1 and killed.get("COMPLETE", 0) < 14
    rerun = subprocess.run([sys.executable, str(tmp_path / "run.py")], env=env, capture_output=True, text=True,
                           timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"complete 14 recovered {killed['RUNNING']}" in rerun.stdout
    final = _states(db)
    assert final.get("COMPLETE") == 14 and "RUNNING" not in final and final.get("FAIL") == killed["RUNNING"]


def test_the_reference_point_is_the_study_trial(tmp_path):
    """With the real simulator: the first point is the base set, and its completion time is that
    of hsc trial --condition SHR --subject 0 --seed 0 (10.30 s)."""
    from hsc.trial import run_trial

    config = TuneConfig(subjects=(0,), conditions=("SHR",), timeout=30.0, weights={"completion_time": 1.0,
                                                                                    "cue_roughness": 1.0})
    summary = run_tune(tmp_path / "r", 1, config, executor="serial")
    expected = run_trial("SHR", 0, 0, timeout=30.0).metrics["completion_time"]
    points = pd.read_csv(tmp_path / "r" / "points.csv")
    assert points.loc[0, "user_attrs_completion_time"] == pytest.approx(expected, abs=1e-9)
    assert 1.0 <= points.loc[0, "user_attrs_cue_roughness"] < 3.0  # TV per stroke ~1.1 (docs/control.md)
    assert summary.best_file is not None and SystemParams.load(summary.best_file) == STUDY_PARAMS


@pytest.mark.skipif(not __import__("importlib").util.find_spec("ray"), reason="needs Ray")
def test_the_search_runs_on_ray(tmp_path, bowl, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    config = TuneConfig(subjects=(0, 1), conditions=("SHR",), weights={"completion_time": 1.0}, trial_fn_override=BOWL)
    summary = run_tune(tmp_path / "ray", 4, config, space=BOWL_SPACE, executor="ray", workers=2)
    assert summary.complete == 4 and summary.failed == 0


# ------------------------------------------------------------------------------------------ validation


def test_the_paired_comparison_of_two_studies():
    rng = np.random.default_rng(0)
    rows_b, rows_t = [], []
    for subject in range(6):
        for condition in ("SHR", "T"):
            base = 12.0 + subject + rng.normal()
            rows_b.append({"subject": subject, "condition": condition, "completion_time": base, "success": 1.0})
            tuned = base - 2.0 + rng.normal(0, 0.1)
            rows_t.append({"subject": subject, "condition": condition, "completion_time": tuned,
                           "success": float(subject != 3 or condition != "T")})
    out = compare_frames(pd.DataFrame(rows_t), pd.DataFrame(rows_b))
    ct = out["metrics"]["completion_time"]
    per_subject_t = pd.DataFrame(rows_t).groupby("subject")["completion_time"].mean().to_numpy()
    per_subject_b = pd.DataFrame(rows_b).groupby("subject")["completion_time"].mean().to_numpy()
    d = per_subject_t - per_subject_b
    half = 2.5705818366147395 * d.std(ddof=1) / math.sqrt(6)  # t(0.975, 5)
    assert ct["mean_difference"] == pytest.approx(d.mean()) and ct["ci95"] == pytest.approx([d.mean() - half,
                                                                                              d.mean() + half])
    assert ct["wilcoxon_p"] == pytest.approx(0.03125)  # all six differences negative: 2 / 2^6
    assert out["success"] == {"successes_tuned": 11, "successes_base": 12, "only_tuned": 0, "only_base": 1,
                              "mcnemar_p": 1.0}


# ------------------------------------------------------------------------------------------ the command


def test_hsc_tune_searches_writes_and_validates(tmp_path, bowl, capsys):
    from hsc.cli import main

    out = tmp_path / "cli"
    code = main(["tune", str(out), "--points", "4", "--subjects", "0", "--conditions", "SHR", "--trial-fn", BOWL,
                 "--executor", "serial", "--weights", "completion_time=1", "--validate-subjects", "2"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "4 points complete" in text and (out / "best.toml").is_file()
    report = (out / "validation" / "report.md").read_text()
    assert "2 held-out subjects (seed 1000), 16 paired trials" in report and "| completion_time |" in report
    # a user error is one line and exit 2
    code = main(["tune", str(tmp_path / "bad"), "--weights", "speed=1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "unknown objectives speed" in err[0]


# ------------------------------------------------------------------------------------------ the autonomy knob


def test_a_choice_knob_over_the_autonomy_level(tmp_path):
    from hsc.tune import ChoiceKnob, autonomy_knob

    knob = autonomy_knob(["none", "pointing+roll"])
    assert knob.parameters == ("control.autonomy",)
    with pytest.raises(InvalidParameter, match="knob control.autonomy: ControlParams.autonomy must be one of none"):
        autonomy_knob(["pointing", "sideways"])
    with pytest.raises(InvalidParameter, match="control.k_B2 is not a word-valued parameter"):
        ChoiceKnob("gain", ("0.5", "1.0"), ("control.k_B2",))
    with pytest.raises(InvalidParameter, match="listed twice"):
        autonomy_knob(["none", "none"])
    space = BOWL_SPACE.with_knob(knob)
    assert space.point_of(STUDY_PARAMS)["control.autonomy"] == "none"  # the base's pointing is not a choice
    assert default_space(autonomy_levels=["pointing", "none"]).point_of(STUDY_PARAMS)["control.autonomy"] == "pointing"
    point = {"cost.collision.rho": 1e-3, "control.k_B2": 0.5, "control.autonomy": "pointing+roll"}
    assert space.apply(STUDY_PARAMS, point).control.autonomy == "pointing+roll"
    with pytest.raises(InvalidParameter, match="'pointing' is not one of none, pointing[+]roll"):
        space.overrides(dict(point, **{"control.autonomy": "pointing"}))
    path = tmp_path / "space.toml"
    path.write_text('[knobs.level]\nchoices = ["pointing", "pointing+approach"]\ntargets = ["control.autonomy"]\n'
                    '[knobs."control.k_B2"]\nlow = 0.1\nhigh = 1.0\n')
    loaded = load_space(path)
    assert loaded.knobs[0] == ChoiceKnob("level", ("pointing", "pointing+approach"), ("control.autonomy",))
    path.write_text('[knobs.level]\nchoices = ["pointing"]\nlow = 1.0\ntargets = ["control.autonomy"]\n')
    with pytest.raises(InvalidParameter, match="unknown keys low [(]a knob with choices"):
        load_space(path)


def test_the_search_finds_the_best_autonomy_level(tmp_path, bowl):
    import tune_standin

    from hsc.tune import autonomy_knob

    config = TuneConfig(subjects=(0,), conditions=("SHR",), weights={"completion_time": 1.0}, sampler_seed=2,
                        trial_fn_override=BOWL)
    levels = ("none", "pointing", "pointing+roll", "pointing+approach")
    space = SearchSpace((Knob("control.k_B2", 0.05, 1.0),)).with_knob(autonomy_knob(levels))
    summary = run_tune(tmp_path / "a", 24, config, space=space, executor="serial")
    best = SystemParams.load(summary.best_file)
    assert best.control.autonomy == tune_standin.BEST_LEVEL and summary.best_choices == {
        "control.autonomy": tune_standin.BEST_LEVEL}
    assert 'autonomy = "pointing+roll"' in summary.best_file.read_text()
    points = pd.read_csv(tmp_path / "a" / "points.csv")
    assert points.loc[0, "params_control.autonomy"] == "pointing"  # the base set first
    assert set(points["params_control.autonomy"]) <= set(levels) and points["params_control.autonomy"].nunique() > 2


def test_hsc_tune_searches_the_autonomy_level_and_validates_at_it(tmp_path, bowl, capsys):
    from hsc.cli import main
    from hsc.study.store import StudyStore
    from tests.test_cli_errors import one_line_error

    out = tmp_path / "cli"
    code = main(["tune", str(out), "--points", "12", "--subjects", "0", "--conditions", "SHR", "--trial-fn", BOWL,
                 "--executor", "serial", "--weights", "completion_time=1", "--validate-subjects", "2",
                 "--autonomy-levels", "none,pointing+roll", "--space", str(_k_b2_space(tmp_path))])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "control.autonomy pointing+roll -> " in text
    report = (out / "validation" / "report.md").read_text()
    assert "Autonomy level: base pointing, tuned pointing+roll." in report
    with StudyStore.open(out / "validation" / "tuned", readonly=True) as store:
        assert 'autonomy = "pointing+roll"' in store.info["params_toml"]
        shr = [t["metrics"]["completion_time"] for t in store.trials() if t["condition"] == "SHR"]
    with StudyStore.open(out / "validation" / "base", readonly=True) as store:
        shr_base = [t["metrics"]["completion_time"] for t in store.trials() if t["condition"] == "SHR"]
    assert np.mean(shr) < np.mean(shr_base)  # the tuned level is 2 s faster in the double
    line = one_line_error(capsys, ["tune", str(tmp_path / "bad"), "--autonomy-levels", "pointing,upside"])
    assert "unknown autonomy level 'upside'; valid: none, pointing" in line
    assert main(["tune", str(tmp_path / "t_only"), "--points", "1", "--subjects", "0", "--conditions", "THR",
                 "--trial-fn", BOWL, "--executor", "serial", "--validate-subjects", "0", "--autonomy-levels",
                 "none,pointing"]) == 0
    assert "warning: the autonomy level acts only under shared control" in capsys.readouterr().err


def _k_b2_space(tmp_path: Path) -> Path:
    path = tmp_path / "k_b2.toml"
    path.write_text('[knobs."control.k_B2"]\nlow = 0.05\nhigh = 1.0\n')
    return path
