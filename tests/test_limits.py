"""Joint acceleration and jerk limits (hsc.control.limits) and the sampled-passivity bound of the
haptic channel (hsc.control.stiffness), alone and inside SharedController.step."""

from __future__ import annotations

import numpy as np
import pytest

import hsc
from hsc.control.guidance import guidance_force
from hsc.control.limits import JointRateLimiter
from hsc.control.operator_arm import operator_arm_command
from hsc.control.status import ControlStatus, Mode
from hsc.control.stiffness import HESSIAN_STEP, channel_map, channel_scaling, rendered_stiffness
from hsc.devices.master_dynamics import MasterDevice
from hsc.errors import InvalidParameter
from hsc.trial import STUDY_PARAMS

T = 0.01  # [s] control period
A_MAX = np.array([7.5, 7.5, 7.5, 15.0, 15.0, 15.0])  # [rad/s^2] the defaults
J_MAX = np.array([375.0, 375.0, 375.0, 750.0, 750.0, 750.0])  # [rad/s^3]
QDOT_MAX = np.full(6, 4.0)
RTOL = 1e-9

# SHR, subject 0, seed 0 at t = 9.3 s (before the fix): near phase, 9 mm from the cube, A's wrist
# 3.6 cm from B; the rendered stiffness along v_x is 2.5 kN/m (b / T = 200 N/m; with subject 0's hand
# damping the sampled loop is stable up to about 1.7 kN/m)
Q_A = np.array([-0.316598, -0.888268, 2.846499, 0.03956, 1.28893, -0.326433])
Q_B = np.array([-0.737291, -1.409911, 2.770712, 0.534175, 1.663062, -0.805891])
CUBE = np.array([-0.05, 0.0, 0.2249995])
BOX = np.array([0.12, 0.03, 0.259999])


def run_limiter(limiter, wanted):
    sent = [limiter.velocity.copy()]
    for w in wanted:
        sent.append(limiter.step(w).qdot)
    sent = np.array(sent)
    acc = np.diff(sent, axis=0) / T
    jerk = np.diff(np.vstack([np.zeros((1, 6)), acc]), axis=0) / T  # at rest before: a_{-1} = 0
    return sent[1:], acc, jerk


def limiter():
    return JointRateLimiter(A_MAX, J_MAX, QDOT_MAX, T)


def test_limits_hold_at_every_tick_for_random_commands():
    rng = np.random.default_rng(0)
    wanted = rng.uniform(-1, 1, (3000, 6)) * QDOT_MAX * rng.choice([0.01, 0.3, 1.0], (3000, 1))
    sent, acc, jerk = run_limiter(limiter(), wanted)
    assert np.all(np.isfinite(sent))
    assert np.all(np.abs(sent) <= QDOT_MAX * (1 + RTOL))
    assert np.all(np.abs(acc) <= A_MAX * (1 + RTOL))
    assert np.all(np.abs(jerk) <= J_MAX * (1 + RTOL))
    # the limits are used, not undercut: on some ticks the binding joint is exactly at its limit
    assert np.isclose((np.abs(acc) / A_MAX).max(), 1.0, rtol=1e-9)
    assert np.isclose((np.abs(jerk) / J_MAX).max(), 1.0, rtol=1e-9)
    assert (np.isclose((np.abs(acc) / A_MAX).max(axis=1), 1.0, rtol=1e-9)).mean() > 0.01


def test_one_scale_factor_keeps_the_direction():
    """From rest toward a wanted command, every tick's command is parallel to it (MoveIt-style
    common scaling, not per-joint clipping), and it arrives without overshooting."""
    w = np.array([1.0, -0.5, 0.2, 2.0, 0.0, -1.0])
    sent, acc, _ = run_limiter(limiter(), [w] * 60)
    direction = w / np.linalg.norm(w)
    for v in sent:
        assert np.linalg.norm(v - (v @ direction) * direction) < 1e-12
    assert np.allclose(sent[-1], w, atol=1e-12)
    assert (sent @ direction).max() <= np.linalg.norm(w) * 1.01  # overshoot < 1 %
    # the joint with the largest change relative to its limit (joint 1: 1.0 / 7.5) reaches its limit
    assert np.isclose(np.abs(acc[:, 0]).max(), A_MAX[0], rtol=1e-9)


def test_commands_within_the_limits_pass_unchanged():
    t = np.arange(400) * T
    wanted = 0.2 * np.outer(np.sin(2 * np.pi * 0.5 * t), np.ones(6))  # 0.5 Hz: 0.63 rad/s^2, 3.9 rad/s^3
    lim = limiter()
    lim.reset(wanted[0])
    out = np.array([lim.step(w).qdot for w in wanted])
    assert np.allclose(out, wanted, atol=1e-12)


def test_non_finite_wanted_command_brakes_and_stays_finite():
    lim = limiter()
    for _ in range(30):
        lim.step(np.full(6, 2.0))
    before = lim.velocity.copy()
    result = lim.step(np.array([np.nan, 1.0, np.inf, 0.0, 0.0, 0.0]))
    assert np.all(np.isfinite(result.qdot))
    assert np.all(np.abs(result.qdot) <= np.abs(before) + 1e-12)  # toward rest


def test_reset_forgets_the_previous_command():
    lim = limiter()
    for _ in range(50):
        lim.step(np.ones(6))
    lim.reset()
    first = lim.step(np.ones(6)).qdot
    assert np.allclose(first, J_MAX[0] * T * T * np.ones(6), rtol=1e-9)  # one tick of jerk from rest, common factor
    lim.reset(np.ones(6))
    assert np.allclose(lim.step(np.ones(6)).qdot, np.ones(6))


def test_limits_are_validated():
    with pytest.raises(InvalidParameter):
        hsc.ControlParams(acceleration_limit_a=(7.5, -1.0, 7.5, 15.0, 15.0, 15.0))
    with pytest.raises(InvalidParameter):
        hsc.ControlParams(jerk_limit_b=())
    with pytest.raises(InvalidParameter):
        hsc.ControlParams(handle_damping=0.0)
    system = hsc.paper_system()
    bad = system.params.with_overrides({"control.acceleration_limit_a": [7.5, 7.5]})
    with pytest.raises(InvalidParameter, match="6 values"):
        hsc.SharedController(hsc.DualArmSystem(system.arm_a, system.arm_b, system.environment, bad),
                             hsc.Condition.parse("T"))
    with pytest.raises(InvalidParameter):
        hsc.SharedController(system, hsc.Condition.parse("T"), control_period=0.0)


def test_limits_round_trip_through_toml(tmp_path):
    params = STUDY_PARAMS.with_overrides({"control.acceleration_limit_b": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                                          "control.jerk_limit_a": [10.0] * 6, "control.stiffness_bound": False,
                                          "control.handle_damping": 3.5})
    path = tmp_path / "p.toml"
    params.save(path)
    assert hsc.SystemParams.load(path) == params


def controller_run(system, condition, ticks, u_m_of, **kwargs):
    controller = hsc.SharedController(system, hsc.Condition.parse(condition), **kwargs)
    q_a, q_b = system.configuration("home")
    cube, box = system.layout.objects["cube"].position, system.layout.objects["parallelepiped"].position
    commands = []
    for k in range(ticks):
        cmd = controller.step(hsc.Observation(q_a, q_b, cube, box), u_m_of(k))
        commands.append(cmd)
        q_a, q_b = q_a + T * cmd.qdot_a, q_b + T * cmd.qdot_b
    return controller, commands


def test_controller_limits_both_arms_and_reports_it():
    system = hsc.paper_system(STUDY_PARAMS)
    rng = np.random.default_rng(3)
    pushes = rng.normal(0, 0.15, (80, 6)) * np.array([1, 1, 1, 3, 3, 3])  # a jerky operator
    controller, commands = controller_run(system, "TR", 80, lambda k: pushes[k])
    for arm in ("a", "b"):
        sent = np.array([np.zeros(6)] + [getattr(c, f"qdot_{arm}") for c in commands])
        acc = np.diff(sent, axis=0) / T
        jerk = np.diff(np.vstack([np.zeros((1, 6)), acc]), axis=0) / T
        assert np.all(np.abs(acc) <= A_MAX * (1 + RTOL)) and np.all(np.abs(jerk) <= J_MAX * (1 + RTOL))
    law = np.array([c.qdot_a_law for c in commands])
    assert (np.abs(np.diff(law, axis=0)) / T > A_MAX).any()  # the law alone would break them
    flags = ControlStatus.OK
    for c in commands:
        flags |= c.status
    assert ControlStatus.A_ACCELERATION_LIMITED in flags and ControlStatus.A_JERK_LIMITED in flags
    assert ControlStatus.B_JERK_LIMITED in flags  # B starts its servoing from rest
    assert "acceleration limits" in " ".join(ControlStatus.A_ACCELERATION_LIMITED.describe())
    # reset: the next command is again the first step from rest
    controller.reset()
    q_a, q_b = system.configuration("home")
    first = controller.step(hsc.Observation(q_a, q_b, system.layout.objects["cube"].position,
                                            system.layout.objects["parallelepiped"].position), pushes[0])
    assert np.allclose(first.qdot_a, commands[0].qdot_a)


def test_rate_limits_off_sends_the_law():
    system = hsc.paper_system(STUDY_PARAMS.with_overrides({"control.limit_joint_rates": False}))
    _, commands = controller_run(system, "T", 5, lambda k: np.full(6, 0.05))
    for c in commands:
        assert np.array_equal(c.qdot_a, c.qdot_a_law) and np.array_equal(c.qdot_b, c.qdot_b_law)


# ----------------------------------------------------------------------------- stiffness bound
def test_channel_scaling_bounds_the_stiffness_and_leaves_soft_directions():
    rng = np.random.default_rng(5)
    bound = np.array([200.0] * 3 + [2.0] * 3)
    for _ in range(50):
        M = rng.normal(size=(6, 6))
        K = M @ np.diag(rng.uniform(0, 3000, 6)) @ M.T * rng.uniform(0.001, 1)
        K[3:, :] *= 0.01
        K[:, 3:] *= 0.01
        S, limited = channel_scaling(K, bound)
        root = np.sqrt(bound)
        scaled = S.T @ K @ S / np.outer(root, root)
        assert np.linalg.eigvalsh(0.5 * (scaled + scaled.T)).max() <= 1 + 1e-9
        Kn = K / np.outer(root, root)
        lam, W = np.linalg.eigh(Kn)
        assert limited == (lam.max() > 1)
        # the soft directions pass unchanged (in the normalised coordinates, where S~ is symmetric)
        Sn = root[:, None] * S / root[None, :]
        assert np.allclose(Sn @ W[:, lam <= 1], W[:, lam <= 1], atol=1e-9)
    S, limited = channel_scaling(np.diag([100.0, 50, 0, 1.0, 0, 0]), bound)
    assert not limited and np.array_equal(S, np.eye(6))


def rendered_stiffness_fd(controller_factory, obs, u_probe=1e-4, dq=1e-6):
    """-(d cue / d handle displacement) by finite differences through the real controller: the
    handle displacement dx moves the slave by G dx (G from qdot_a per u_m), the cue changes by -K dx."""
    def cmd(o, u):
        return controller_factory().step(o, u)

    base = cmd(obs, np.zeros(6))
    G = np.zeros((6, 6))
    for i in range(6):
        e = np.zeros(6)
        e[i] = u_probe
        G[:, i] = (cmd(obs, e).qdot_a_law - cmd(obs, -e).qdot_a_law) / (2 * u_probe)
    dF = np.zeros((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = dq
        plus = hsc.Observation(obs.q_a + d, obs.q_b, obs.object_a, obs.target_b)
        minus = hsc.Observation(obs.q_a - d, obs.q_b, obs.object_a, obs.target_b)
        dF[:, j] = (cmd(plus, np.zeros(6)).unsaturated_force - cmd(minus, np.zeros(6)).unsaturated_force) / (2 * dq)
    K = -dF @ G
    return 0.5 * (K + K.T), base


@pytest.fixture(scope="module")
def study_system():
    return hsc.paper_system(STUDY_PARAMS)


def test_rendered_stiffness_near_b_is_bounded(study_system):
    """At the configuration of the former limit cycle the haptic channel renders over 2 kN/m along
    the orbit direction v_x (2.5 kN/m here); with the bound, S^T K S <= b / T (200 N/m) in every direction."""
    obs = hsc.Observation(Q_A, Q_B, CUBE, BOX)
    off = study_system.params.with_overrides({"control.stiffness_bound": False})
    sys_off = hsc.DualArmSystem(study_system.arm_a, study_system.arm_b, study_system.environment, off)
    K_off, cmd_off = rendered_stiffness_fd(lambda: hsc.SharedController(sys_off, hsc.Condition.parse("SHR")), obs)
    assert cmd_off.mode is Mode.NEAR
    assert np.linalg.eigvalsh(K_off[:3, :3]).max() > 2000.0
    K_on, cmd_on = rendered_stiffness_fd(lambda: hsc.SharedController(study_system, hsc.Condition.parse("SHR")), obs)
    assert ControlStatus.CUE_STIFFNESS_LIMITED in cmd_on.status
    c = study_system.params.control
    root = np.sqrt(np.array([c.handle_damping] * 3 + [c.handle_rotational_damping] * 3) / T)
    unit = np.outer(root, root)  # stiffness in units of the bound b / T per axis
    assert np.linalg.eigvalsh(K_off / unit).max() > 5.0
    # the channel G S renders S^T K S: its stiffest direction sits at the bound (within 10 % for the
    # geometric stiffness the bound leaves out and the difference steps)
    S = cmd_on.channel_scaling
    assert 0.9 <= np.linalg.eigvalsh(S.T @ K_off @ S / unit).max() <= 1.1
    # measured through the real controller (S itself varies with q_A too): at most the bound
    assert np.linalg.eigvalsh(K_on / unit).max() <= 1.1


def test_scaled_channel_keeps_the_power_balance(study_system):
    """With S, the slave gets S u_m and the cue is S^T f: u_m^T f_m + grad_qA H^T qdot_A = 0
    (eq 22's skew-symmetric interconnection, near phase, matched gains)."""
    rng = np.random.default_rng(7)
    obs = hsc.Observation(Q_A, Q_B, CUBE, BOX)
    zero = hsc.SharedController(study_system, hsc.Condition.parse("SHR")).step(obs, np.zeros(6))
    for _ in range(10):
        u_m = rng.normal(0, 0.02, 6) * np.array([1, 1, 1, 0, 0, 1])  # w_x, w_y are locked in the near phase
        cmd = hsc.SharedController(study_system, hsc.Condition.parse("SHR")).step(obs, u_m)
        assert cmd.channel_scaling is not None
        operator_part = cmd.qdot_a_law - zero.qdot_a_law  # eq 11 minus its alignment term
        power = u_m @ cmd.unsaturated_force + cmd.cost.grad_a @ operator_part
        assert abs(power) < 1e-9 * (1 + abs(u_m @ cmd.unsaturated_force))


def hand_held_loop(system, ticks=120):
    """The real controller, the simulated master and a hand holding the handle still (subject 0's
    K = 355 N/m, B = 15 N s/m), the arms integrating the commands, from the configuration of the
    former limit cycle. Returns the cue f_x per control tick."""
    controller = hsc.SharedController(system, hsc.Condition.parse("SHR"))
    device = MasterDevice(controller.device)
    x0 = device.position.copy()
    q_a, q_b = Q_A.copy(), Q_B.copy()
    K, B, K_r, B_r = 355.0, 15.0, 15.0, 0.77
    locked = np.zeros(6, dtype=bool)
    cue = []
    x_e = r_e = None
    for _ in range(ticks):
        cmd = controller.step(hsc.Observation(q_a, q_b, CUBE, BOX), device.twist)
        if x_e is None:  # the operator leans against the cue (as in the trial): equilibrium at the start
            x_e, r_e = x0 - cmd.master_force[:3] / K, -cmd.master_force[3:] / K_r
        if not np.array_equal(cmd.locked_axes, locked):
            locked = cmd.locked_axes
            device.lock_axes(locked)
        for _ in range(10):
            u = device.twist
            f_h = np.concatenate([K * (x_e - device.position) - B * u[:3],
                                  K_r * (r_e - device.rotation_vector) - B_r * u[3:]])
            device.step(cmd.master_force, f_h, T / 10)
        cue.append(cmd.master_force[0])
        q_a, q_b = q_a + T * cmd.qdot_a, q_b + T * cmd.qdot_b
    return np.array(cue)


def test_no_limit_cycle_at_the_former_one(study_system):
    """Closed loop at 100 Hz: without the bound the cue at this configuration oscillates and grows
    (the 11 Hz limit cycle); with it the tick-to-tick change of the cue dies out. The joint rate
    limits are off in both runs: this pins the bound alone."""
    def variant(**overrides):
        params = study_system.params.with_overrides({"control.limit_joint_rates": False, **overrides})
        return hsc.DualArmSystem(study_system.arm_a, study_system.arm_b, study_system.environment, params)

    cue_off = hand_held_loop(variant(**{"control.stiffness_bound": False}))
    cue_on = hand_held_loop(variant())
    rough_off = np.abs(np.diff(cue_off))
    rough_on = np.abs(np.diff(cue_on))
    assert rough_off[-40:].max() > 2 * rough_off[10:50].max() or rough_off[-40:].max() > 1.0  # grows
    assert rough_on[-40:].max() < 0.05  # N per tick: settled


# --- braking before the joint limits --------------------------------------------------------------

Q_LO, Q_HI = np.full(6, -1.0), np.full(6, 1.0)


def drive_toward_limit(start, v0, wanted, ticks=300):
    """The limiter fed back the joint positions of an ideal robot that interpolates each command over
    the period (q advances by T (v_prev + v) / 2); returns positions, commands and accelerations."""
    lim = JointRateLimiter(A_MAX, J_MAX, QDOT_MAX, T, Q_LO, Q_HI)
    lim.reset(np.full(6, v0))
    q, v_prev = np.full(6, start), np.full(6, v0)
    qs, vs, braked = [], [], []
    for _ in range(ticks):
        result = lim.step(np.full(6, wanted), q)
        q = q + T * (v_prev + result.qdot) / 2
        v_prev = result.qdot
        qs.append(q)
        vs.append(result.qdot)
        braked.append(result.position_braked)
    vs = np.array(vs)
    acc = np.diff(np.vstack([np.full((1, 6), v0), vs]), axis=0) / T
    return np.array(qs), vs, acc, braked


@pytest.mark.parametrize("start, v0", [(-1.0 + 1e-3, 0.0), (0.0, 0.0), (0.6, 0.0), (0.0, 1.0), (0.3, 1.5)])
def test_a_joint_driven_into_its_limit_brakes_within_the_limits_and_stops_before_it(start, v0):
    qs, vs, acc, braked = drive_toward_limit(start, v0, QDOT_MAX[0])
    assert np.all(qs < Q_HI)  # the robot's own position stop is never needed
    assert np.all(qs[-1] > Q_HI - 0.02)  # and the joint gets there: it is braked, not frozen far away
    assert np.all(np.abs(acc) <= A_MAX * (1 + RTOL))  # decelerating within a_max
    assert np.all(np.abs(vs[-1]) < 1e-6) and any(braked)
    # the same toward the lower limit
    qs, vs, acc, _ = drive_toward_limit(-start, -v0, -QDOT_MAX[0])
    assert np.all(qs > Q_LO) and np.all(np.abs(acc) <= A_MAX * (1 + RTOL))


def test_a_joint_coasting_toward_its_limit_brakes_on_its_own():
    """The law asks for (almost) nothing, the arm's common factor is set by a joint with a large change:
    the joint near its limit still brakes at its own limit (the arm's slow common rate would not stop it)."""
    lim = JointRateLimiter(A_MAX, J_MAX, QDOT_MAX, T, Q_LO, Q_HI)
    lim.reset(np.array([0.0, 0.0, -2.5, 0.0, 1.4, 0.0]))
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.85, 0.0])
    v_prev = lim.velocity.copy()
    for _ in range(100):
        result = lim.step(np.zeros(6), q)
        q = q + T * (v_prev + result.qdot) / 2
        v_prev = result.qdot
        assert q[4] < Q_HI[4]
    assert abs(v_prev[4]) < 1e-6


def test_braking_caps_and_away_from_the_limit():
    lim = JointRateLimiter(A_MAX, J_MAX, QDOT_MAX, T, Q_LO, Q_HI)
    up, down = lim.braking_caps(np.full(6, 0.995))
    assert np.all(up < 1e-9) and np.all(down > 3.0)  # at the margin: nothing toward the limit
    # moving away from a limit is not braked
    result = lim.step(np.full(6, -0.01), np.full(6, 0.999))
    assert not result.position_braked and np.all(result.qdot < 0.0)
    with pytest.raises(InvalidParameter):
        JointRateLimiter(A_MAX, J_MAX, QDOT_MAX, T, Q_LO, None)
    with pytest.raises(InvalidParameter):
        JointRateLimiter(A_MAX, J_MAX, QDOT_MAX, T, Q_HI, Q_LO)


def _reference_step(lim, wanted, q):
    """The limiter's step in plain NumPy (module docstring of hsc.control.limits), kept as the oracle of the
    compiled kernel: the same operations, so the two must agree to the last bit."""
    T, a_max, j_max = lim.period, lim.acceleration_max, lim.jerk_max
    w = np.asarray(wanted, dtype=float)
    if not np.all(np.isfinite(w)):
        w = np.zeros(lim.dof)
    braked = False
    own = np.zeros(lim.dof, dtype=bool)
    if q is not None and lim.q_min is not None:
        up, down = lim.braking_caps(np.asarray(q, dtype=float))
        capped = np.minimum(np.maximum(w, -down), up)
        own = (capped != w) | (lim.velocity > up) | (lim.velocity < -down)
        braked = bool(own.any())
        w = capped
    v, a_prev = lim.velocity, lim.acceleration
    e = w - v
    abs_e = np.abs(e)
    moving = abs_e > 1e-15
    s, s_joint = 1.0, np.ones(lim.dof)
    if moving.any():
        ae, jm = abs_e[moving], j_max[moving]
        brake = np.sqrt((0.5 * jm * T) ** 2 + 2.0 * jm * ae) - 0.5 * jm * T
        bound = np.minimum(1.0, np.minimum(a_max[moving], brake) * T / ae)
        s_joint[moving] = bound
        common = bound if not braked else bound[~own[moving]]
        s = float(common.min()) if common.size else 1.0
    target = np.where(own, s_joint, s) * e / T if braked else (s / T) * e
    change = target - a_prev
    abs_change = np.abs(change)
    r = 1.0
    big = abs_change > j_max * T
    if big.any():
        r_joint = np.ones(lim.dof)
        r_joint[big] = j_max[big] * T / abs_change[big]
        r = float(r_joint.min())
        if braked:
            rest = r_joint[~own]
            change = np.where(own, r_joint, float(rest.min()) if rest.size else 1.0) * change
        else:
            change = r * change
    a = np.clip(a_prev + change, -a_max, a_max)
    qdot = v + T * a
    speed = False
    excess = float(np.max(np.abs(qdot) / lim.qdot_max))
    if excess > 1.0 + 1e-12:
        qdot = qdot / excess
        a = (qdot - v) / T
        speed = True
    return qdot, a, (s < 1.0 - 1e-12, r < 1.0 - 1e-12, speed, braked)


@pytest.mark.parametrize("with_range", [True, False])
def test_compiled_step_equals_the_numpy_form_bit_for_bit(with_range):
    rng = np.random.default_rng(7)
    n = 6
    kwargs = {"q_min": -np.full(n, 1.0), "q_max": np.full(n, 1.2)} if with_range else {}
    lim = JointRateLimiter(np.full(n, 7.5), np.full(n, 375.0), np.full(n, 2.0), 0.01, **kwargs)
    q = rng.uniform(-0.9, 1.1, n)
    flags_seen = set()
    for k in range(3000):
        wanted = rng.normal(0.0, 1.5, n) if k % 50 < 40 else np.full(n, 3.0 * np.sign(rng.normal()))
        if k % 97 == 0:
            wanted[k % n] = np.nan
        v_before, a_before = lim.velocity.copy(), lim.acceleration.copy()
        ref = JointRateLimiter(np.full(n, 7.5), np.full(n, 375.0), np.full(n, 2.0), 0.01, **kwargs)
        ref.velocity, ref.acceleration = v_before, a_before
        want_qdot, want_a, want_flags = _reference_step(ref, wanted, q if with_range else None)
        got = lim.step(wanted, q if with_range else None)
        np.testing.assert_array_equal(got.qdot, want_qdot)
        np.testing.assert_array_equal(lim.acceleration, want_a)
        flags = (got.acceleration_limited, got.jerk_limited, got.speed_scaled, got.position_braked)
        assert flags == want_flags
        flags_seen.add(flags)
        q = np.clip(q + 0.01 * got.qdot, -1.0, 1.2)
    # the run went through the limiter's branches, not only the pass-through
    assert any(f[0] for f in flags_seen) and any(f[1] for f in flags_seen)
    if with_range:
        assert any(f[3] for f in flags_seen)


def test_rendered_stiffness_batch_equals_column_by_column(study_system):
    """rendered_stiffness takes all its difference steps in one grads_at call (the compiled batch of
    ConstraintCost.grad_a_at_many): K equals, bitwise, one grad_a_at per column of G (the former loop),
    a zero column of G included (no step, a zero Hessian column)."""
    cost, arm_a, arm_b = study_system.cost, study_system.arm_a, study_system.arm_b
    kin_b = arm_b.kinematics(Q_B)
    grad0 = cost.evaluate(arm_a.kinematics(Q_A), kin_b).grad_a
    G = np.random.default_rng(8).normal(0.0, 3.0, (6, 6))
    G[:, 4] = 0.0
    HG = np.zeros_like(G)
    for i in range(6):
        g = G[:, i]
        norm = float(np.sqrt(g @ g))
        if norm < 1e-12:
            continue
        h = HESSIAN_STEP / norm
        HG[:, i] = (cost.grad_a_at(Q_A + h * g, kin_b) - grad0) / h
    K = 0.7 * (G.T @ HG)
    want = 0.5 * (K + K.T)
    calls = []

    def grads_at(Q):
        calls.append(Q.shape)
        return cost.grad_a_at_many(Q, kin_b)

    got = rendered_stiffness(G, grads_at, grad0, Q_A, 0.7)
    assert calls == [(5, 6)] and np.array_equal(got, want)
    assert np.abs(want).max() > 1.0  # H curves along these directions: the comparison means something


# SR, subject 0, seed 0 at t = 15.8 s (tests/test_control.py): far phase at A's joint-limit barrier; in SHR
# both the descent's step limit and the stiffness bound act
FAR_QA = np.array([-0.32338058, 0.42331108, -0.36443156, 0.04582746, 2.08952633, -0.34137263])
FAR_QB = np.array([-0.84918017, -1.68107014, 3.0872631, 0.60566189, 1.5671246, -0.80555304])
FAR_CUBE = np.array([-4.99718434e-02, -1.17208624e-05, 2.24999219e-01])


def _law_one_step_at_a_time(controller, obs, u_m, law):
    """Arm A's law, cue and S of a tick as separate evaluations: the descent's difference step by
    ConstraintCost.grad_a_at, then the law again with the limited descent, then the stiffness bound
    (rendered_stiffness on the law's channel), then the law again through S."""
    system, params = controller.system, controller.params
    kin_a, kin_b = system.arm_a.kinematics(obs.q_a), system.arm_b.kinematics(obs.q_b)
    g = system.cost.evaluate(kin_a, kin_b).grad_a

    box = controller._joint_box(obs.q_a)  # the speeds toward the joint limits the law yields to

    def law_at(u, grad):
        return operator_arm_command(law, kin_a, u, obs.object_a, grad, system.arm_a.qdot_max, params,
                                    joint_box=box)

    a, grad_law, descent_limited = law_at(u_m, g), g, False
    first = a  # the stiffness bound's channel is the first evaluation's (one batch of difference steps)
    if law is Mode.FAR:
        rot = a.inverse[:, 3:]
        d = rot @ (rot.T @ g)
        h = HESSIAN_STEP / float(np.sqrt(d @ d))
        curvature = float(d @ (system.cost.grad_a_at(obs.q_a + h * d, kin_b) - g)) / h
        factor = min(1.0, float(g @ d) / curvature / (params.k_A2 * controller.control_period))
        if factor < 1.0:
            grad_law, descent_limited = factor * g, True
            a = law_at(u_m, grad_law)
    G, k = channel_map(law, first, params, None, False)
    K = rendered_stiffness(G, lambda Q: np.array([system.cost.grad_a_at(q, kin_b) for q in Q]), g, obs.q_a,
                           params.k_M / k)
    S, limited = channel_scaling(K, controller._stiffness_bound)
    if limited:
        a = law_at(S @ u_m, grad_law)
    raw = guidance_force(law, a, g, params.k_M)  # the adjoint of the commanding evaluation's map
    if limited:
        raw = S.T @ raw
    return a.qdot, raw, S if limited else None, descent_limited


@pytest.mark.parametrize("where", ["far", "near"])
def test_the_tick_batches_its_difference_steps_and_equals_them_one_at_a_time(study_system, where, monkeypatch):
    """SharedController.step takes the far descent's step and the stiffness bound's steps in one
    grad_a_at_many call (A, and so d and G, do not depend on u_m or on the descended gradient) and runs
    the law at most twice: the law, cue and S equal, bitwise, the separate evaluations of the steps."""
    q_a, q_b, cube = (FAR_QA, FAR_QB, FAR_CUBE) if where == "far" else (Q_A, Q_B, CUBE)
    obs = hsc.Observation(q_a, q_b, cube, BOX)
    cost = study_system.cost
    batches = []
    grad_a_at_many = cost.grad_a_at_many

    def counted(Q, kin_b):
        batches.append(np.shape(Q))
        return grad_a_at_many(Q, kin_b)

    for u_m in np.random.default_rng(3).normal(0.0, 0.03, (3, 6)):
        controller = hsc.SharedController(study_system, hsc.Condition.parse("SHR"))
        batches.clear()
        with monkeypatch.context() as patch:
            patch.setattr(cost, "grad_a_at_many", counted)
            cmd = controller.step(obs, u_m)
        law = cmd.interface.mode
        assert law is (Mode.FAR if where == "far" else Mode.NEAR)
        assert ControlStatus.CUE_STIFFNESS_LIMITED in cmd.status
        qdot, raw, S, descent_limited = _law_one_step_at_a_time(controller, obs, u_m, law)
        assert descent_limited == (where == "far") == (ControlStatus.A_DESCENT_STEP_LIMITED in cmd.status)
        used = 3 if law is Mode.FAR else 4  # the master axes the channel uses (hsc.control.stiffness)
        assert batches == [((1 if where == "far" else 0) + used, 6)]  # the descent's step first
        assert np.array_equal(cmd.qdot_a_law, qdot)
        assert np.array_equal(cmd.unsaturated_force, raw)
        assert np.array_equal(cmd.channel_scaling, S)


def test_the_controller_status_carries_each_limiters_flags(study_system):
    """SharedController maps each arm's limiter flags (JointRateLimiter.command) onto its own status
    bits, arm by arm and flag by flag: the same as a limiter of the same parameters stepped beside it."""
    controller = hsc.SharedController(study_system, hsc.Condition.parse("THR"))
    twin = {name: JointRateLimiter(lim.acceleration_max, lim.jerk_max, lim.qdot_max, lim.period, lim.q_min, lim.q_max)
            for name, lim in controller.limiters.items()}
    bits = {"a": (ControlStatus.A_ACCELERATION_LIMITED, ControlStatus.A_JERK_LIMITED,
                  ControlStatus.A_VELOCITY_SCALED, ControlStatus.A_POSITION_BRAKED),
            "b": (ControlStatus.B_ACCELERATION_LIMITED, ControlStatus.B_JERK_LIMITED,
                  ControlStatus.B_VELOCITY_SCALED, ControlStatus.B_POSITION_BRAKED)}
    seen = set()
    push, back = np.array([0.2, -0.1, 0.1, 0.3, 0.0, -0.2]), np.array([-0.2, 0.1, 0.0, 0.0, 0.3, 0.0])
    twists = [push] * 8 + [np.zeros(6)] * 4 + [back] * 6
    for u_m in twists:
        cmd = controller.step(hsc.Observation(Q_A, Q_B, CUBE, BOX), u_m)
        for name, wanted, q, sent in (("a", cmd.qdot_a_law, Q_A, cmd.qdot_a), ("b", cmd.qdot_b_law, Q_B, cmd.qdot_b)):
            result = twin[name].step(wanted, q)
            np.testing.assert_array_equal(sent, result.qdot)
            flags = (result.acceleration_limited, result.jerk_limited, result.speed_scaled, result.position_braked)
            for bit, flag in zip(bits[name], flags, strict=True):
                assert (bit in cmd.status) == flag, (name, bit)
                if flag:
                    seen.add(bit)
    assert {ControlStatus.A_ACCELERATION_LIMITED, ControlStatus.A_JERK_LIMITED} <= seen


def test_channel_scaling_skips_the_eigendecomposition_only_where_nothing_exceeds_the_bound():
    """Where Gershgorin's bound shows no eigenvalue above the bound, S = I without eigh; elsewhere the
    eigendecomposition: either way S equals the full computation's (random K around the bound)."""
    bound = np.array([200.0] * 3 + [2.0] * 3)
    root = np.sqrt(bound)
    rng = np.random.default_rng(5)
    skipped = scaled = 0
    for _ in range(400):
        M = rng.normal(0.0, 1.0, (6, 6))
        K_n = M @ M.T * rng.uniform(0.02, 0.4)  # normalised stiffness, largest eigenvalue around 1
        K = K_n * np.outer(root, root)
        S, limited = channel_scaling(K, bound)
        lam, W = np.linalg.eigh(K_n)
        over = lam > 1.0
        if over.any():
            Wo = W[:, over]
            S_n = np.eye(6) - (Wo * (1.0 - 1.0 / np.sqrt(lam[over]))) @ Wo.T
            want = (S_n / root[:, None]) * root[None, :]
            np.testing.assert_allclose(S, want, rtol=1e-12, atol=1e-12)
            assert limited
            scaled += 1
        else:
            assert not limited and np.array_equal(S, np.eye(6))
            gersh = (np.diag(K_n) + np.abs(K_n).sum(axis=1) - np.abs(np.diag(K_n))).max()
            skipped += gersh < 1.0
    assert scaled > 50 and skipped > 20  # both paths taken
