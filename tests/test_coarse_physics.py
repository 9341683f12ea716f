"""Coarse physics for searches: the explicit opt-in of SimRates, a trial at the coarse rate, and
``hsc tune --physics-hz`` handing the rate to the search's trials (not to the validation)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsc.errors import InvalidParameter
from hsc.sim.config import COARSEST_PHYSICS_HZ, MIN_PHYSICS_HZ, SimRates

TESTS = Path(__file__).resolve().parent


def test_coarse_physics_needs_the_explicit_opt_in():
    with pytest.raises(InvalidParameter) as refused:
        SimRates(physics_hz=500.0)
    message = str(refused.value)
    assert "\n" not in message and "allow_coarse_physics=True" in message and "1000 Hz" in message
    rates = SimRates.for_search()
    assert rates.physics_hz == 500.0 and rates.substeps == 5 and rates.allow_coarse_physics
    assert SimRates(physics_hz=600.0, allow_coarse_physics=True).substeps == 6
    assert SimRates().physics_hz == MIN_PHYSICS_HZ and not SimRates().allow_coarse_physics
    assert COARSEST_PHYSICS_HZ == 500.0
    with pytest.raises(InvalidParameter, match=r"must be >= 500 Hz even with allow_coarse_physics, got 400.0"):
        SimRates.for_search(400.0)  # not measured sound (200 Hz flipped 15 of 48 outcomes)
    with pytest.raises(InvalidParameter, match="integer multiple of control_hz"):
        SimRates.for_search(550.0)  # 5.5 physics steps per 10 ms period
    with pytest.raises(InvalidParameter, match="allow_coarse_physics must be a bool"):
        SimRates(physics_hz=500.0, allow_coarse_physics=1)  # type: ignore[arg-type]
    # a permission, not physics: the default rates' repr (in every trial's param_hash) is unchanged
    assert repr(SimRates()) == "SimRates(control_hz=100.0, master_hz=1000.0, physics_hz=1000.0)"
    assert SimRates(allow_coarse_physics=True) == SimRates()


def test_a_trial_at_coarse_physics_grasps_and_lifts():
    """SHR, subject 0 lifts the cube at 10.30 s at 1 kHz; at 500 Hz within 0.1 s of that."""
    from hsc.trial import run_trial

    timesteps = set()
    result = run_trial("SHR", 0, 0, rates=SimRates.for_search(), timeout=14.0,
                       frame_callback=lambda plant, t: timesteps.add(plant.model.opt.timestep))
    m = result.metrics
    assert timesteps == {0.002}  # the plant did run at the coarse rate
    assert m["success"] and m["reason"] != "timeout" and abs(m["completion_time"] - 10.30) < 0.1
    assert m["collisions"] == 0 and 3.0 < m["peak_force"] < 4.0


@pytest.fixture
def standin(monkeypatch):
    pytest.importorskip("optuna")
    monkeypatch.syspath_prepend(str(TESTS))
    import tune_standin

    tune_standin.RATES_SEEN.clear()
    return tune_standin


def test_hsc_tune_physics_hz_reaches_the_search_trials_but_not_the_validation(tmp_path, standin, capsys):
    from hsc.cli import main

    code = main(["tune", str(tmp_path / "t"), "--points", "2", "--subjects", "0", "--conditions", "SHR,T",
                 "--trial-fn", "tune_standin:rates_trial", "--executor", "serial", "--weights",
                 "completion_time=1", "--physics-hz", "500", "--validate-subjects", "1"])
    out = capsys.readouterr().out
    assert code == 0, out
    seen = standin.RATES_SEEN
    search, validation = seen[:4], seen[4:]  # 2 points x 1 subject x 2 conditions, then 2 studies x 8 trials
    assert len(validation) == 16 and all(r is None for r in validation)  # the default rates, comparable
    assert all(isinstance(r, SimRates) and r.physics_hz == 500.0 and r.substeps == 5 for r in search)
    assert "physics 500 Hz" in out and "default rates" in out
    assert "# Scored with physics at 500 Hz" in (tmp_path / "t" / "best.toml").read_text()
    # a rate the plant refuses is one line and exit 2
    code = main(["tune", str(tmp_path / "bad"), "--physics-hz", "200", "--trial-fn", "tune_standin:rates_trial"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and ">= 500 Hz" in err[0]


def test_the_physics_rate_is_part_of_a_search_folder(tmp_path, standin):
    from hsc.tune import Knob, SearchSpace, TuneConfig, run_tune
    from hsc.tune.search import TuneFolderError

    config = TuneConfig(subjects=(0,), conditions=("SHR",), weights={"completion_time": 1.0},
                        trial_fn_override="tune_standin:rates_trial")
    space = SearchSpace((Knob("cost.collision.rho", 1e-4, 2e-2, log=True),))
    run_tune(tmp_path / "coarse", 1, config, space=space, executor="serial", rates=SimRates.for_search())
    with pytest.raises(TuneFolderError, match="other settings"):
        run_tune(tmp_path / "coarse", 2, config, space=space, executor="serial")
    # the default rates given explicitly are the same search as none given
    run_tune(tmp_path / "default", 1, config, space=space, executor="serial")
    again = run_tune(tmp_path / "default", 2, config, space=space, executor="serial", rates=SimRates())
    assert again.complete == 2
    assert [SimRates.for_search(), None, None] == standin.RATES_SEEN
