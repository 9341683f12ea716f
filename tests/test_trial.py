"""Trials of the user study in the simulated scene (paper sec. IV): the virtual participant
(hsc.operator) and the trial loop (hsc.trial).

Every condition must be completable by one subject; repeated trials are identical; an
impossible trial times out cleanly; with B still and no haptics some approaches hit B. The
participant's parts have their own tests (tests/test_operator_*.py)."""

from __future__ import annotations

import numpy as np
import pytest

import hsc
from hsc.operator import Phase
from hsc.trial import METRIC_KEYS, STUDY_PARAMS, TrialResult, run_trial

CONDITIONS = [c.name for c in hsc.ALL_CONDITIONS]
TIMEOUT = 60.0  # [s] simulated; subject 0 needs well under half of it in every condition


@pytest.fixture(scope="module")
def study() -> hsc.DualArmSystem:
    """The paper scene with the study's gains (what run_trial uses by default)."""
    return hsc.paper_system(STUDY_PARAMS)


@pytest.fixture(scope="module")
def trials(study: hsc.DualArmSystem) -> dict[str, TrialResult]:
    """Subject 0, seed 0, every condition (shared by several tests)."""
    return {name: run_trial(name, 0, 0, system=study, timeout=TIMEOUT) for name in CONDITIONS}


def _summary(result: TrialResult) -> str:
    m = result.metrics
    return (f"{m['condition']:>4}: success={m['success']} time={m['completion_time']} collisions={m['collisions']} "
            f"path={m['path_length']:.3f} m d_min={m['min_distance']:.4f} m peak_f={m['peak_force']:.2f} N "
            f"mean_f={m['mean_force']:.2f} N v_B={m['mean_speed_b']:.4f} m/s "
            f"port passive={m['passive_port']} with H={m['passive_with_h']} "
            f"RTF={m['duration'] / m['wall_time']:.2f}")


# SR, subject 0 was a known failure here until shared control yielded to the joint limits: in the near
# phase eq 11's alignment and the operator's descent turned A's wrist (joint 5) into its upper limit at
# t = 6 s, where the rate limiter braked it and the descent stalled (docs/control.md, "Yielding to the
# joint limits"). Every condition of subject 0 now completes.
_KNOWN_FAILURES: dict[str, str] = {}


@pytest.mark.parametrize("name", [pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=_KNOWN_FAILURES[c]))
                                  if c in _KNOWN_FAILURES else c for c in CONDITIONS])
def test_every_condition_can_be_completed(trials: dict[str, TrialResult], name: str) -> None:
    result = trials[name]
    m = result.metrics
    print(_summary(result))
    assert tuple(m) == METRIC_KEYS
    assert m["success"] is True and m["reason"] == "lifted", m["reason"]
    assert 0.0 < m["completion_time"] <= m["duration"] < TIMEOUT
    assert m["condition"] == name and m["subject"] == 0 and m["seed"] == 0 and m["version"] == hsc.__version__
    assert len(m["param_hash"]) == 16 and int(m["param_hash"], 16) >= 0
    assert 0.3 < m["path_length"] < 10.0  # home -> pregrasp -> grasp -> lift is >= 0.5 m of straight lines
    assert m["passive_port"] is True and m["port_surplus"] <= 0.05  # eq 20 at the master port, with the tank
    assert isinstance(m["passive_with_h"], bool)
    assert (m["passivity_violation_time"] is None) == m["passive_with_h"]
    if not m["passive_with_h"]:
        assert 0.0 <= m["passivity_violation_time"] <= m["duration"] and m["passivity_surplus"] > 0.0
    assert result.phase_times["LIFT"] > result.phase_times["CLOSE"] > result.phase_times["DESCEND"] > 0.0
    condition = hsc.Condition.parse(name)
    if not condition.haptics:
        assert m["peak_force"] == 0.0 and m["mean_force"] == 0.0
    else:
        assert m["peak_force"] > 0.0
    if not condition.reactive_b and m["collisions"] == 0:
        assert m["mean_speed_b"] < 1e-3  # B only servoes its (still) target (a collision pushes it)
    # the series: one row per control tick, aligned
    s = result.series
    n = len(s["t"])
    assert n == round(m["duration"] / 0.01) + 1
    np.testing.assert_allclose(np.diff(s["t"]), 0.01, atol=1e-9)
    for key, shape in [("q_a", (n, 6)), ("q_b", (n, 6)), ("u_m", (n, 6)), ("f_m", (n, 6)), ("f_h", (n, 6)),
                       ("H", (n,)), ("d_min", (n,)), ("speed_b", (n,)), ("mode", (n,)), ("phase", (n,)),
                       ("gripper_closed", (n,)), ("clutch", (n,)), ("collisions", (n,))]:
        assert s[key].shape == shape, key
    terms = [k for k in s if k.startswith("H_")]
    assert sorted(terms) == sorted(f"H_{t}" for t in hsc.paper_system().cost.names)
    np.testing.assert_allclose(sum(s[k] for k in terms), s["H"], rtol=1e-9, atol=1e-12)
    assert m["min_distance"] == pytest.approx(s["d_min"].min())
    assert m["peak_force"] == pytest.approx(np.linalg.norm(s["f_m"][:, :3], axis=1).max())
    assert set(s["mode"]) <= ({"teleop"} if not condition.shared_control else {"far", "near"})
    assert set(s["phase"]) <= {p.value for p in Phase}
    assert np.all(np.diff(s["collisions"]) >= 0) and s["collisions"][-1] == m["collisions"]
    # the clutch decouples: no force while it is held, no twist at the tick after it was pressed
    assert np.all(s["f_m"][s["clutch"]] == 0.0) and np.all(s["u_m"][1:][s["clutch"][:-1]] == 0.0)
    assert s["gripper_closed"][-1] and not s["gripper_closed"][0]


def test_metrics_table(trials: dict[str, TrialResult]) -> None:
    """Prints the eight conditions side by side (pytest -s)."""
    keys = [k for k in METRIC_KEYS if k not in ("condition", "version", "param_hash")]
    print("\n" + "metric".ljust(16) + "".join(name.rjust(12) for name in CONDITIONS))
    for key in keys:
        row = []
        for name in CONDITIONS:
            v = trials[name].metrics[key]
            row.append((f"{v:.4g}" if isinstance(v, float) else str(v)[:11]).rjust(12))
        print(key.ljust(16) + "".join(row))
    sim = sum(t.metrics["duration"] for t in trials.values())
    wall = sum(t.metrics["wall_time"] for t in trials.values())
    print(f"real-time factor: {sim / wall:.2f} ({sim:.1f} s simulated in {wall:.1f} s)")
    assert len({t.metrics["param_hash"] for t in trials.values()}) == 1


def test_same_seed_same_trial(trials: dict[str, TrialResult]) -> None:
    first = trials["SHR"]
    again = run_trial("SHR", 0, 0, timeout=TIMEOUT)  # default system: the same scene and gains
    strip = [{k: v for k, v in r.metrics.items() if k != "wall_time"} for r in (first, again)]
    assert strip[0] == strip[1]
    assert first.series.keys() == again.series.keys()
    for key in first.series:
        np.testing.assert_array_equal(first.series[key], again.series[key], err_msg=key)
    other = run_trial("SHR", 0, 1, timeout=2.0)  # another population: another subject
    assert other.profile != first.profile


def test_unreachable_cube_times_out() -> None:
    far = hsc.paper_system(STUDY_PARAMS, overrides={"object.cube.position": [0.9, 0.0, 0.225]})  # 1.4 m from A
    frames: list[float] = []
    result = run_trial("T", 0, 0, system=far, timeout=2.0, frame_callback=lambda plant, t: frames.append(t))
    m = result.metrics
    assert m["success"] is False and m["completion_time"] is None
    assert m["reason"] == "timeout in phase APPROACH after 2 s"
    assert m["duration"] == pytest.approx(2.0, abs=0.011)
    assert tuple(m) == METRIC_KEYS and len(result.series["t"]) == 201
    np.testing.assert_allclose(frames, result.series["t"])  # one frame per control tick


@pytest.fixture(scope="module")
def still_b(study: hsc.DualArmSystem) -> list[dict]:
    """Condition S (B still, no cues) for subjects 0-3."""
    return [run_trial("S", subject, 0, system=study, timeout=TIMEOUT).metrics for subject in range(4)]


def test_reactive_b_keeps_away(trials: dict[str, TrialResult]) -> None:
    """With B reactive (eq 7's null-space term) the same subject passes farther from B and never
    touches it; with B still it comes within the sphere envelopes."""
    for still, reactive in (("S", "SR"), ("T", "TR"), ("SH", "SHR"), ("TH", "THR")):
        m_still, m_reactive = trials[still].metrics, trials[reactive].metrics
        assert m_reactive["collisions"] == 0
        assert m_reactive["min_distance"] > m_still["min_distance"] + 0.01, (still, reactive)
    assert trials["S"].metrics["min_distance"] < 0.0  # the envelopes overlap: a near miss or a hit


STILL_B_KNOWN_FAILURE = 2  # S, subject 2: times out (test_still_b_subject_2_completes)


def test_still_b_without_haptics_gets_hit(still_b: list[dict]) -> None:
    """The paper saw A-B collisions without cues and with B still: some of subjects 0-3 hit B
    (the operator misjudges depth on the way and does not anticipate B), and still complete
    (all but subject 2, the known failure below)."""
    for m in still_b:
        print(f"S, subject {m['subject']}: {m['collisions']} collision(s), d_min {m['min_distance']:.4f} m, "
              f"success {m['success']}")
        if m["subject"] != STILL_B_KNOWN_FAILURE:
            assert m["success"]
    assert 0 < sum(m["collisions"] > 0 for m in still_b) < len(still_b)


@pytest.mark.xfail(strict=True, reason="S subject 2: after its collision with B, A's joints sit at the "
                                       "joint-limit and environment barriers; without a cue the operator "
                                       "retries until the timeout (docs/control.md, 'What is still failing')")
def test_still_b_subject_2_completes(still_b: list[dict]) -> None:
    assert still_b[STILL_B_KNOWN_FAILURE]["success"]


def test_free_motion_joint_accelerations_within_the_limits(trials: dict[str, TrialResult]) -> None:
    """Subject 0, every condition, while the operator approaches (before the descent to the cube and any
    A-B contact): the joint accelerations from second differences of the logged q_a, q_b at 100 Hz stay
    within 1.05 x the controller's limits (the braking before the joint limits and the servo's
    interpolation with inertia feed-forward; before them, 1.04-1.3 in most trials)."""
    limits = {"a": np.array(STUDY_PARAMS.control.acceleration_limit_a),
              "b": np.array(STUDY_PARAMS.control.acceleration_limit_b)}
    for name, result in trials.items():
        s = result.series
        free = (s["phase"] == "APPROACH") & (s["collisions"] == 0)
        first_descent = np.argmax(s["phase"] != "APPROACH")
        free[first_descent:] = False
        for arm in ("a", "b"):
            q = s[f"q_{arm}"]
            acc = np.abs(q[2:] - 2 * q[1:-1] + q[:-2]) / 0.01**2
            window = free[2:] & free[1:-1] & free[:-2]
            assert window.sum() > 100, name
            ratio = (acc[window] / limits[arm]).max()
            assert ratio <= 1.05, (name, arm, ratio)


def test_bad_inputs() -> None:
    with pytest.raises(hsc.InvalidParameter):
        run_trial("XYZ")
    with pytest.raises(hsc.InvalidParameter):
        run_trial("T", timeout=-1.0)


def test_task_clock_starts_at_the_operators_first_command(trials: dict[str, TrialResult]) -> None:
    """completion_time runs from the operator's first commanded handle motion, the same rule in every
    condition (the end of the visual reaction time for subject 0); completion_time_arm from the arm's
    first motion, which in S starts at t = 0 with the autonomy's descent (eq 13)."""
    starts = set()
    for name, result in trials.items():
        m = result.metrics
        if not m["success"]:
            continue
        assert m["completion_time"] == pytest.approx(m["duration"] - m["first_command"], abs=1e-9), name
        assert m["completion_time_arm"] == pytest.approx(m["duration"] - m["first_motion"], abs=1e-9), name
        assert m["first_motion"] == result.first_motion and m["population"] == "expert"
        assert m["first_command"] >= result.profile.visual_delay - 0.011, name
        starts.add(round(m["first_command"], 6))
        if hsc.Condition.parse(name).shared_control:
            assert m["first_motion"] == 0.0 and m["completion_time_arm"] > m["completion_time"]
    assert len(starts) == 1  # the same start in every condition for one subject
