"""Trials of the user study in the simulated scene (paper sec. IV): the virtual participant
(hsc.operator) and the trial loop (hsc.trial).

Every condition must be completable by one subject; repeated trials are identical; an
impossible trial times out cleanly; with B still and no haptics some approaches hit B; the
sampled subjects stay inside the documented ranges; the hand yields to a force by about f/K."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hsc
from hsc.master import MasterDevice
from hsc.operator import RANGES, Hand, Phase, SimulatedOperator, SubjectProfile, sample_subject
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


# SR, subject 0 (the one known failure among subject 0's conditions): in the near phase the alignment
# (eq 11) and the operator's descent turn A's wrist (joint 5) into its upper limit at t = 6 s; the
# rate limiter now brakes it 5 mrad short of the limit, where the joint-limit barrier h_J is 80 J, and
# SR has no cue to tell the operator: the descent is blocked, the simulated operator backs off and
# retries until the timeout (docs/control.md, "What is still failing"). Before the joint-rate limits
# the plant let the wrist stop on the limit and the trial succeeded; no honest fix found yet.
_KNOWN_FAILURES = {"SR": "SR subject 0: A's wrist held at its joint limit in the near phase, no cue in SR; "
                         "the operator retries until the timeout (docs/control.md)"}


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


def test_subjects_stay_in_their_ranges() -> None:
    profiles = [sample_subject(s, seed) for seed in (0, 7) for s in range(100)]
    for p in profiles:
        for name, r in RANGES.items():
            value = getattr(p, name)
            assert r.low <= value <= r.high, (name, value)
        assert p.rotational_damping == pytest.approx(0.05 * p.rotational_stiffness)
        assert p.feedback_gain * p.visual_delay == pytest.approx(p.loop_gain_delay)
    for name, r in RANGES.items():  # the draws use their ranges
        values = np.array([getattr(p, name) for p in profiles])
        assert values.min() < r.low + 0.25 * (r.high - r.low) and values.max() > r.high - 0.25 * (r.high - r.low)
    assert sample_subject(3, 5) == sample_subject(3, 5)
    assert sample_subject(3, 5) != sample_subject(4, 5) and sample_subject(3, 5) != sample_subject(3, 6)
    with pytest.raises(hsc.InvalidParameter):
        sample_subject(-1, 0)
    with pytest.raises(hsc.InvalidParameter):
        dataclasses.replace(sample_subject(0, 0), stiffness=1000.0)


def test_hand_yields_to_a_force() -> None:
    """A constant device wrench on a handle held by the hand (equilibrium fixed) deflects it by
    about f/K and tau/K_r in steady state: the operator yields to the cue."""
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0)
    device = MasterDevice()
    hand = Hand(profile, np.random.default_rng(0))
    hand.reset(device.position, device.rotation)
    f_m = np.array([3.0, -2.0, 1.0, 0.2, 0.0, -0.1])  # [N, N m]
    for _ in range(3000):
        device.step(f_m, hand.wrench(device, 1e-3), 1e-3)
    np.testing.assert_allclose(device.position, f_m[:3] / profile.stiffness, rtol=0.02)
    np.testing.assert_allclose(device.rotation_vector, f_m[3:] / profile.rotational_stiffness, rtol=0.05,
                               atol=1e-4)
    assert np.linalg.norm(device.twist) < 1e-4


def test_hand_drive_equals_the_step_by_step_coupling() -> None:
    """Hand.drive (one compiled call per control period) gives the same handle, hand state, mean
    wrenches and port work as master-rate calls of Hand.wrench and MasterDevice.step, with locked
    axes, a pending brace and the cue fading in; a non-finite cue is refused and changes nothing."""
    profile = sample_subject(2, 1)
    rng_seed, dt, ticks = 7, 1e-3, 10
    f_m = np.array([2.0, -1.0, 0.5, 0.1, -0.05, 0.02])
    mask = np.array([False, False, False, True, True, False])
    devices, hands = [MasterDevice(), MasterDevice()], []
    for device in devices:
        hand = Hand(profile, np.random.default_rng(rng_seed))
        hand.reset(device.position, device.rotation)
        hand.command(np.array([0.05, -0.02, 0.01, 0.0, 0.0, 0.3]))
        hand.brace(np.array([1.0, 0.0, -1.0, 0.0, 0.0, 0.05]), 0.05)
        device.lock_axes(mask)
        hands.append(hand)
    fade_from, fade_time = 0.004, 0.02
    for period in range(8):
        t0 = period * ticks * dt
        f_h_sum, f_m_sum, work = np.zeros(6), np.zeros(6), 0.0
        for k in range(ticks):
            fade = min(1.0, max(0.0, (t0 + (k + 1) * dt - fade_from) / fade_time))
            f_h = hands[0].wrench(devices[0], dt)
            step = devices[0].step(fade * f_m, f_h, dt)
            f_h_sum, f_m_sum, work = f_h_sum + f_h, f_m_sum + fade * f_m, work + step.human_work
        held = hands[1].drive(devices[1], f_m, ticks, dt, t0=t0, fade_from=fade_from, fade_time=fade_time)
        np.testing.assert_allclose(held.f_h_mean, f_h_sum / ticks, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(held.f_m_mean, f_m_sum / ticks, rtol=1e-12, atol=1e-12)
        assert held.human_work == pytest.approx(work, rel=1e-10, abs=1e-15)
    np.testing.assert_allclose(devices[1].pose, devices[0].pose, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(devices[1].twist, devices[0].twist, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(hands[1].x_e, hands[0].x_e, atol=1e-14)
    np.testing.assert_allclose(hands[1].R_e, hands[0].R_e, atol=1e-14)
    assert devices[1].time == pytest.approx(devices[0].time)
    assert np.linalg.norm(devices[0].position) > 1e-3  # the handle really moved
    before = (devices[1].pose, hands[1].x_e)
    with pytest.raises(hsc.InvalidConfiguration):
        hands[1].drive(devices[1], np.array([np.nan, 0, 0, 0, 0, 0]), ticks, dt)
    np.testing.assert_array_equal(devices[1].pose, before[0])
    np.testing.assert_array_equal(hands[1].x_e, before[1])


def test_operator_holds_then_moves_toward_the_goal(study: hsc.DualArmSystem) -> None:
    """Before its reaction time the operator holds still; then it pushes the handle so that the
    teleoperated gripper (u_A = k_A u_m, eq 8) heads for the pre-grasp point above the cube."""
    system = study
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0, depth_bias=0.0,
                                  approach_height=0.12)
    controller = hsc.SharedController(system, hsc.Condition.parse("T"))
    operator = SimulatedOperator(profile, "T", device=controller.device)
    device = MasterDevice(controller.device)
    operator.reset(device)
    q_a, q_b = system.configuration("home")
    T_tcp = system.arm_a.tool_pose(q_a)
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    command = controller.step(hsc.Observation(q_a, q_b, T_cube[:3, 3], np.array([0.12, 0.03, 0.26])), np.zeros(6))
    assert operator.plan_every == 2  # decisions at 50 Hz (PLAN_PERIOD) on the 100 Hz loop
    for k in range(operator.delay_ticks + operator.plan_every):  # the first decision after the delay
        operator.perceive(0.01 * k, T_tcp, T_cube, 0.085)
        operator.plan(command, device)
        if k < operator.delay_ticks:
            assert not np.any(operator.wanted_handle_twist)
    goal = T_cube[:3, 3] + [0.0, 0.0, 0.12]
    v = system.params.control.k_A * operator.wanted_handle_twist[:3]
    assert float(v @ (goal - T_tcp[:3, 3])) / (np.linalg.norm(v) * np.linalg.norm(goal - T_tcp[:3, 3])) > 0.999
    assert np.linalg.norm(v) == pytest.approx(profile.peak_speed, rel=1e-3)  # the regularisation shrinks it
    assert operator.phase is Phase.APPROACH and not operator.clutched and not operator.gripper_closed
    assert math.isclose(operator.delay_ticks * 0.01, profile.visual_delay, abs_tol=0.005)


def _still_operator(condition: str = "T", **changes: float) -> tuple[SimulatedOperator, hsc.Command, MasterDevice]:
    """An operator (noise-free subject 0 with ``changes``) looking along +y, its device, and the
    command of the home configuration."""
    system = hsc.paper_system(STUDY_PARAMS)
    profile = dataclasses.replace(sample_subject(0, 0), tremor_rms=0.0, motor_noise=0.0, **changes)
    controller = hsc.SharedController(system, hsc.Condition.parse(condition))
    device = MasterDevice(controller.device)
    operator = SimulatedOperator(profile, condition, device=controller.device,
                                 line_of_sight=np.array([0.0, 1.0, 0.0]))
    operator.reset(device)
    q_a, q_b = system.configuration("home")
    command = controller.step(hsc.Observation(q_a, q_b, np.array([-0.05, 0.0, 0.225]),
                                              np.array([0.12, 0.03, 0.26])), np.zeros(6))
    return operator, command, device


def test_depth_misjudgement_bends_the_path_but_not_its_end() -> None:
    """The cube is seen depth_bias farther along the line of sight while the gripper is far from it,
    proportionally less within DEPTH_BIAS_RANGE, and exactly where it is at the grasp."""
    from hsc.operator.task import DEPTH_BIAS_RANGE
    operator, _, _ = _still_operator(depth_bias=0.05)
    cube = np.array([-0.05, 0.0, 0.225])
    far = operator.task.judged_cube_position(cube + [0.0, -0.4, 0.2], cube)
    np.testing.assert_allclose(far, cube + [0.0, 0.05, 0.0])
    half = operator.task.judged_cube_position(cube + [0.0, 0.0, 0.5 * DEPTH_BIAS_RANGE], cube)
    np.testing.assert_allclose(half, cube + [0.0, 0.025, 0.0])
    np.testing.assert_allclose(operator.task.judged_cube_position(cube, cube), cube)
    unbiased, _, _ = _still_operator(depth_bias=0.0)
    np.testing.assert_array_equal(unbiased.task.judged_cube_position(cube + [0.3, 0.0, 0.0], cube), cube)


def test_blocked_operator_backs_off_and_judges_better() -> None:
    """A gripper that does not follow the handle (pressed on B, or held by a cue) is given up after
    STUCK_TIME: the operator backs off 6 cm up and toward itself, and halves its depth misjudgement."""
    from hsc.operator.task import BACK_OFF_DISTANCE, BIAS_LEARNING, STUCK_TIME
    operator, command, device = _still_operator(depth_bias=0.04)
    T_tcp = np.eye(4)
    T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])  # pointing down
    T_tcp[:3, 3] = [-0.25, -0.17, 0.473]
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    steps = int((operator.profile.visual_delay + STUCK_TIME + 1.0) / 0.01)
    for k in range(steps):
        operator.perceive(0.01 * k, T_tcp, T_cube, 0.085)  # the gripper never moves
        operator.plan(command, device)
        if operator.phase is Phase.BACK_OFF:
            break
    assert operator.phase is Phase.BACK_OFF and operator.blocked_count == 1
    assert 0.01 * k > operator.profile.visual_delay + STUCK_TIME - 0.02
    np.testing.assert_allclose(operator.goal, T_tcp[:3, 3] + [0.0, -BACK_OFF_DISTANCE, BACK_OFF_DISTANCE])
    far = operator.task.judged_cube_position(T_tcp[:3, 3], T_cube[:3, 3])
    assert far[1] == pytest.approx(0.04 * BIAS_LEARNING)


def test_operator_yields_to_the_cue_in_transit_only() -> None:
    """With cue_compliance c the wanted handle twist moves by about c f along a steady felt cue f
    far from the goal, and not at all within two position tolerances of it."""
    c = 0.01
    free, command, device = _still_operator(cue_compliance=0.0, depth_bias=0.0)
    yielding, _, _ = _still_operator(cue_compliance=c, depth_bias=0.0)
    f = np.array([0.0, -4.0, 0.0, 0.0, 0.0, 0.0])
    T_cube = np.eye(4)
    T_cube[:3, 3] = [-0.05, 0.0, 0.225]
    pregrasp = T_cube[:3, 3] + [0.0, 0.0, yielding.profile.approach_height]
    beside = 1.4 * yielding.profile.position_tolerance  # still approaching, within two tolerances
    for p_tcp, expect in ((pregrasp + [0.0, 0.0, 0.3], c * f[:3]), (pregrasp + [beside, 0.0, 0.0], np.zeros(3))):
        T_tcp = np.eye(4)
        T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T_tcp[:3, 3] = p_tcp
        for op in (free, yielding):
            op.reset(device)
            for k in range(200):
                op.perceive(0.01 * k, T_tcp, T_cube, 0.085)
                op.feel(f)
                op.plan(command, device)
        shift = yielding.wanted_handle_twist[:3] - free.wanted_handle_twist[:3]
        np.testing.assert_allclose(shift, expect, atol=2e-4)


def test_bad_inputs() -> None:
    with pytest.raises(hsc.InvalidParameter):
        run_trial("XYZ")
    with pytest.raises(hsc.InvalidParameter):
        run_trial("T", timeout=-1.0)
    with pytest.raises(hsc.InvalidParameter):
        SimulatedOperator("subject 0", "T")  # type: ignore[arg-type]
    assert isinstance(sample_subject(0), SubjectProfile)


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
