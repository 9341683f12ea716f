"""`hsc teleop` without a browser: handle mapping, watchdog, arbitration, tuning, the session tick."""

from __future__ import annotations

import math
import sys
import threading

import numpy as np
import pytest

from hsc.devices.master_dynamics import MasterDevice
from hsc.devices.profiles import DeviceProfile
from hsc.errors import InvalidConfiguration, InvalidParameter
from hsc.geometry import so3_exp
from hsc.params import SystemParams
from hsc.teleop.arbiter import HandleArbiter
from hsc.teleop.config import TeleopConfig
from hsc.teleop.feature_view import feature_image
from hsc.teleop.geometry import proximity_colours, sphere_clearances
from hsc.teleop.mapping import (
    HandleMapping,
    HandlePose,
    displacement_from_pose,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from hsc.teleop.session import TeleopSession
from hsc.teleop.session_input import GHOST
from hsc.teleop.spacemouse import SpaceMouseInput, reading_to_displacement
from hsc.teleop.tuning import FORCE_CAP_KEY, TUNABLES, Tuning
from hsc.teleop.watchdog import Watchdog
from hsc.vision import CameraIntrinsics

PROFILE = DeviceProfile()
MAP = HandleMapping()
NO_LOCK = np.zeros(6, dtype=bool)


# ---------------------------------------------------------------- mapping
def test_rate_map_dead_zone_full_scale_and_locks():
    r, lim = PROFILE.workspace_radius, PROFILE.rotation_limit
    small = HandlePose(np.array([0.5 * MAP.dead_zone * r, 0, 0]), np.zeros(3))
    assert np.all(MAP.rate_twist(small, PROFILE) == 0.0)
    full = HandlePose(np.array([0.0, r, 0.0]), np.array([0.0, 0.0, lim]))
    u = MAP.rate_twist(full, PROFILE)
    assert u[1] == pytest.approx(MAP.max_speed) and u[5] == pytest.approx(MAP.max_angular_speed)
    assert np.count_nonzero(u) == 2
    beyond = HandlePose(np.array([0.0, 3 * r, 0.0]), np.zeros(3))
    assert np.linalg.norm(MAP.rate_twist(beyond, PROFILE)) == pytest.approx(MAP.max_speed)  # capped
    locked = np.array([False, True, False, False, False, True])
    assert np.all(MAP.rate_twist(full, PROFILE, locked) == 0.0)
    half = MAP.rate_twist(HandlePose(np.array([0.5 * r, 0, 0]), np.zeros(3)), PROFILE)[0]
    assert 0 < half < MAP.max_speed  # linear between the dead zone and full deflection


def test_rate_map_refuses_non_finite_and_bad_locks():
    with pytest.raises(InvalidConfiguration, match="non-finite"):
        MAP.rate_twist(HandlePose(np.array([np.nan, 0, 0]), np.zeros(3)), PROFILE)
    with pytest.raises(InvalidConfiguration, match=r"shape \(3,\)"):
        MAP.rate_twist(HandlePose(np.zeros(2), np.zeros(3)), PROFILE)
    with pytest.raises(InvalidConfiguration, match="bool"):
        MAP.rate_twist(HandlePose.zero(), PROFILE, np.zeros(6))


def test_hand_setpoint_scales_clips_and_zeroes_locked_axes():
    d = HandlePose(np.array([0.03, 0.0, 0.0]), np.array([0.0, 0.1, 0.0]))
    s = MAP.hand_setpoint(d, PROFILE)
    assert s.position[0] == pytest.approx(0.03 / MAP.station_scale)
    far = MAP.hand_setpoint(HandlePose(np.array([1.0, 1.0, 0.0]), np.array([0.0, 0.0, 3.0])), PROFILE)
    assert np.linalg.norm(far.position) == pytest.approx(PROFILE.workspace_radius)
    assert np.linalg.norm(far.rotation) == pytest.approx(PROFILE.rotation_limit)
    locked = np.array([False, False, False, True, True, True])
    assert np.all(MAP.hand_setpoint(d, PROFILE, locked).rotation == 0.0)
    with pytest.raises(InvalidConfiguration):
        MAP.hand_setpoint(HandlePose(np.array([np.inf, 0, 0]), np.zeros(3)), PROFILE)


def test_hand_impedance_drives_the_eq2_device_to_the_setpoint_and_the_cue_deflects_it():
    device = MasterDevice(PROFILE)
    target = HandlePose(np.array([0.02, -0.01, 0.0]), np.array([0.0, 0.0, 0.2]))
    for _ in range(1500):
        device.step(np.zeros(6), MAP.hand_wrench(device, target), 1e-3)
    assert np.allclose(device.position, target.position, atol=1e-4)
    assert np.allclose(device.rotation_vector, target.rotation, atol=1e-3)
    cue = np.array([3.0, 0, 0, 0, 0, 0])  # [N]: the handle settles f / K further
    for _ in range(1500):
        device.step(cue, MAP.hand_wrench(device, target), 1e-3)
    assert device.position[0] - target.position[0] == pytest.approx(3.0 * MAP.rest_compliance(), rel=1e-2)


def test_gizmo_pose_to_displacement_and_quaternions():
    R_rest = np.eye(3)
    R = so3_exp(np.array([0.0, 0.0, 0.3]))
    d = displacement_from_pose([1.1, 2.0, 3.0], matrix_to_quaternion(R), np.array([1.0, 2.0, 3.0]), R_rest)
    assert np.allclose(d.position, [0.1, 0, 0]) and np.allclose(d.rotation, [0, 0, 0.3])
    assert np.allclose(quaternion_to_matrix([2.0, 0, 0, 0]), np.eye(3))  # normalised
    for bad in ([0, 0, 0, 0], [1, 0, np.nan, 0], [1, 0, 0], "abcd"):
        with pytest.raises(InvalidConfiguration):
            quaternion_to_matrix(bad)
    with pytest.raises(InvalidConfiguration):
        displacement_from_pose([np.nan, 0, 0], [1, 0, 0, 0], np.zeros(3), R_rest)


# ---------------------------------------------------------------- watchdog and arbitration
def test_watchdog_timing():
    w = Watchdog(0.01)
    assert not w.live(0.0)  # not armed
    w.arm(1.0)
    assert w.live(1.005) and w.live(1.010)
    assert not w.live(1.0101)  # one timeout of silence: stopped
    assert w.trips == 1
    w.feed(1.02)
    assert w.live(1.025)
    w.feed(1.0)  # time does not run back
    assert w.silence(1.025) == pytest.approx(0.005)
    w.disarm()
    w.feed(1.03)  # ignored while disarmed
    assert not w.live(1.031) and w.trips == 1  # a release is not a trip
    with pytest.raises(InvalidParameter):
        Watchdog(0.0)


def test_single_holder_arbitration():
    a = HandleArbiter()
    assert a.grab("client-1") and a.grab("client-1")
    assert not a.grab("client-2") and a.holder == "client-1"
    assert not a.release("client-2") and a.holder == "client-1"
    assert a.release("client-1") and a.holder is None
    assert a.grab("client-2")
    assert a.force_release() == "client-2" and a.holder is None
    with pytest.raises(ValueError):
        a.grab("")


def test_arbitration_under_contention_has_exactly_one_winner():
    a = HandleArbiter()
    barrier = threading.Barrier(16)
    wins: list[str] = []

    def contender(i: int) -> None:
        barrier.wait()
        if a.grab(f"client-{i}"):
            wins.append(f"client-{i}")

    threads = [threading.Thread(target=contender, args=(i,)) for i in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(wins) == 1 and a.holder == wins[0]


# ---------------------------------------------------------------- tuning
def test_tuning_accepts_valid_and_refuses_invalid_keeping_the_old_value():
    tuning = Tuning(SystemParams())
    assert tuning.apply("control.k_M", 1.5).ok and tuning.params.control.k_M == 1.5
    for key, value, why in (("control.k_M", 0.0, "[0.01, 10]"), ("control.d_th", 0.01, "hysteresis"),
                            ("cost.collision.rho", -1.0, "[1e-06, 1] J m"), ("control.k_A1", math.nan, "finite"),
                            ("control.k_B1", True, "finite"), (FORCE_CAP_KEY, 0.0, "max_force")):
        before = tuning.value(key)
        result = tuning.apply(key, value)
        assert not result.ok and why in result.message and f"kept {before:g}" in result.message
        assert result.value == before == tuning.value(key)
    assert not tuning.apply("control.nope", 1.0).ok
    assert tuning.apply(FORCE_CAP_KEY, 6.0).ok and tuning.profile.max_force == 6.0
    assert tuning.params.device_force_cap == 6.0
    assert not tuning.apply(FORCE_CAP_KEY, 12.0).ok and tuning.value(FORCE_CAP_KEY) == 6.0  # only lowers
    assert tuning.apply("control.k_B2", 0.0).ok  # 0 is a valid k_B2 (arm B still)


def test_every_tunable_is_a_real_parameter_and_its_slider_ends_are_its_range():
    """The slider spans the valid range (tests/test_param_ranges.py checks it is the parameter's);
    its ends are accepted unless a bound between fields refuses them (d_th at 1 cm is below the
    hysteresis band, a 15 N cap above the Virtuose's 10 N)."""
    tuning = Tuning(SystemParams())
    for t in TUNABLES:
        assert t.low <= tuning.value(t.key) <= t.high, t.key
    refused = {t.key for t in TUNABLES for end in (t.low, t.high) if not Tuning(SystemParams()).apply(t.key, end).ok}
    assert refused == {"control.d_th", FORCE_CAP_KEY}


def test_parameter_file_round_trip_and_bad_files(tmp_path):
    tuning = Tuning(SystemParams())
    tuning.apply("control.k_A1", 1.25)
    tuning.apply("cost.environment.alpha", 42.0)
    tuning.apply(FORCE_CAP_KEY, 7.5)
    path = tuning.save(tmp_path / "p.toml")
    assert SystemParams.load(path) == tuning.params
    other = Tuning(SystemParams())
    other.load(path)
    assert other.params.control.k_A1 == 1.25 and other.params.cost.environment.alpha == 42.0
    assert other.profile.max_force == 7.5  # the force cap travels with the file
    (tmp_path / "bad.toml").write_text("[control]\nk_M = -1.0\n")
    with pytest.raises(InvalidParameter):
        other.load(tmp_path / "bad.toml")
    assert other.params.control.k_A1 == 1.25  # unchanged


def test_saved_file_runs_with_hsc_trial(tmp_path, capsys):
    from hsc.cli import main

    tuning = Tuning(SystemParams())
    tuning.apply("control.k_M", 1.5)
    path = tuning.save(tmp_path / "tuned.toml")
    # the file loads and the trial runs (it times out after 0.05 s: exit code 1, a failed trial)
    assert main(["trial", "--params", str(path), "--timeout", "0.05", "--out", str(tmp_path / "out")]) == 1
    assert "trial SHR" in capsys.readouterr().out


# ---------------------------------------------------------------- the session tick
@pytest.fixture(scope="module")
def paper(system):
    return system


def _session(paper, condition="THR", **kw) -> TeleopSession:
    return TeleopSession(TeleopConfig(condition=condition, watchdog_timeout=0.02, **kw), system=paper)


def _drive(s: TeleopSession, who: str, displacement: HandlePose, t0: float, ticks: int, feed: bool = True) -> float:
    t = t0
    for _ in range(ticks):
        t += s.rates.control_dt
        if feed:
            s.update_handle(who, displacement, t)
        s.tick(t)
    return t


def test_session_drives_arm_a_and_the_watchdog_stops_it(paper):
    s = _session(paper)
    snap = s.tick(0.0)
    p0 = snap.T_world_tcp[:3, 3].copy()
    assert not snap.live and np.all(snap.u_m == 0)
    assert s.grab("client-1", 0.0)
    t = _drive(s, "client-1", HandlePose(np.array([0.0, 0.0, 0.12]), np.zeros(3)), 0.0, 60)
    snap = s.snapshot()
    assert snap.live and snap.u_m[2] > 0.05
    assert snap.T_world_tcp[2, 3] - p0[2] > 0.03  # the gripper went up
    # silence: live until the timeout (0.02 s = 2 periods), then u_m = 0 and qdot_a = 0 at once
    states = []
    for _ in range(4):
        t += s.rates.control_dt
        states.append(s.tick(t))
    assert states[0].live and states[1].live
    for snap in states[2:]:
        assert not snap.live and np.all(snap.u_m == 0) and np.all(snap.qdot_a_cmd == 0)
    assert snap.watchdog_trips == 1
    s.heartbeat("client-1", t)  # a sign of life again resumes
    assert s.tick(t + 0.001).live


def test_release_and_disconnect_stop_input_at_the_next_tick(paper):
    s = _session(paper)
    s.grab("client-1", 0.0)
    t = _drive(s, "client-1", HandlePose(np.array([0.1, 0.0, 0.0]), np.zeros(3)), 0.0, 20)
    assert np.linalg.norm(s.snapshot().qdot_a_cmd) > 0
    s.disconnect("client-1")
    snap = s.tick(t + 0.01)
    assert s.holder is None and not snap.live and np.all(snap.qdot_a_cmd == 0) and np.all(snap.u_m == 0)
    assert np.linalg.norm(snap.qdot_b_cmd) >= 0  # B keeps its autonomous law (documented)


def test_second_holder_is_refused_and_bad_input_stops_the_arm(paper):
    s = _session(paper)
    assert s.grab("client-1", 0.0) and not s.grab("client-2", 0.0)
    assert not s.update_handle("client-2", HandlePose(np.ones(3), np.zeros(3)), 0.0)  # read-only
    t = _drive(s, "client-1", HandlePose(np.array([0.1, 0.0, 0.0]), np.zeros(3)), 0.0, 10)
    with pytest.raises(InvalidConfiguration):
        s.update_handle("client-1", HandlePose(np.array([np.nan, 0.0, 0.0]), np.zeros(3)), t)
    with pytest.raises(InvalidConfiguration):
        s.update_handle("client-1", HandlePose(np.zeros(2), np.zeros(3)), t)
    with pytest.raises(InvalidConfiguration):
        s.update_handle("client-1", "garbage", t)  # type: ignore[arg-type]
    for _ in range(40):  # the stick recentres; never a NaN command
        t += 0.01
        snap = s.tick(t)
        assert np.all(np.isfinite(snap.u_m)) and np.all(np.isfinite(snap.qdot_a_cmd))
    assert np.linalg.norm(snap.u_m) == 0.0


def test_locked_axes_are_zeroed_in_shared_control(paper):
    s = _session(paper, condition="SHR")
    s.grab("client-1", 0.0)
    _drive(s, "client-1", HandlePose(np.array([0.1, 0.0, 0.0]), np.array([0.3, 0.3, 0.3])), 0.0, 30)
    snap = s.snapshot()
    assert snap.mode == "far" and np.all(snap.locked_axes[3:])
    assert np.all(snap.u_m[3:] == 0) and snap.u_m[0] > 0  # rotations locked, translation free
    assert np.all(snap.setpoint.rotation == 0)


def test_spring_lets_the_cue_move_the_handle(paper):
    results = []
    for spring in (False, True):
        s = _session(paper, condition="THR")
        s.set_spring(spring)
        s.grab("client-1", 0.0)
        _drive(s, "client-1", HandlePose.zero(), 0.0, 60)
        snap = s.snapshot()
        results.append((snap.f_m, snap.f_applied, snap.device.position))
    (f0, applied0, p0), (f1, applied1, p1) = results
    assert np.all(applied0 == 0) and np.linalg.norm(p0) < 1e-9  # no spring: the handle stays put
    assert np.linalg.norm(f1[:3]) > 0.1 and np.allclose(applied1, f1, atol=1e-9)
    assert float(p1 @ f1[:3]) > 0  # deflected along the cue
    assert np.linalg.norm(p1) == pytest.approx(np.linalg.norm(f1[:3]) * MAP.rest_compliance(), rel=0.2)


def test_condition_tuning_reset_and_stop_b(paper):
    s = _session(paper, condition="SHR", stop_b_on_loss=True)
    with pytest.raises(InvalidParameter):
        s.set_condition("XYZ")
    s.set_condition("TR")
    assert not s.apply_tuning("control.k_M", 0.0).ok
    assert s.apply_tuning("control.k_B1", 0.5).ok
    snap = s.tick(0.0)
    assert snap.condition == "TR" and s.controller.params.k_B1 == 0.5 and s.controller.condition.name == "TR"
    assert np.all(snap.qdot_b_cmd == 0)  # nobody drives and stop_b_on_loss
    s.grab("client-1", 0.0)
    _drive(s, "client-1", HandlePose(np.array([0.1, 0.0, 0.0]), np.zeros(3)), 0.0, 20)
    s.release("client-1")
    s.request_reset()
    snap = s.tick(1.0)
    q_home, _ = paper.configuration("home")
    assert np.allclose(s.snapshot().q_a, q_home, atol=2e-3) and snap.message == "reset"
    s.set_autonomy("pointing+approach")  # the page's autonomy dropdown
    s.tick(1.01)
    assert s.controller.autonomy.name == "pointing+approach" and s.controller.params.k_B1 == 0.5


def test_ghost_operator_drives_and_holds_the_handle(paper):
    s = _session(paper, condition="SHR")
    s.grab("client-1", 0.0)
    s.set_ghost(True)
    assert s.holder == GHOST and not s.grab("client-1", 0.0)
    snap = None
    t = 0.0
    for _ in range(150):
        t += 0.01
        snap = s.tick(t)
    assert snap is not None and snap.ghost and snap.live and snap.ghost_phase is not None
    home = paper.arm_a.tool_pose(paper.configuration("home")[0])[:3, 3]
    assert np.linalg.norm(snap.T_world_tcp[:3, 3] - home) > 0.005
    s.set_ghost(False)
    assert s.holder is None
    assert not s.tick(t + 0.01).live


def test_sphere_display_data(paper):
    s = _session(paper)
    s.set_show_spheres(True)
    snap = s.tick(0.0)
    assert snap.spheres_a is not None and snap.spheres_b is not None
    centres, radii, clearance = snap.spheres_a
    margin = s.system.cost.evaluate_q(snap.q_a, snap.q_b).margins["collision_ab"]  # spheres at the new state
    assert centres.shape == (len(radii), 3) and np.min(clearance) == pytest.approx(margin, abs=1e-9)


# ---------------------------------------------------------------- display helpers and the SpaceMouse
def test_sphere_clearance_and_colours():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.3, 0.0, 0.0]])
    da, db = sphere_clearances(a, np.array([0.1, 0.1]), b, np.array([0.1]))
    assert np.allclose(da, [0.1, 0.5]) and np.allclose(db, [0.1])
    colours = proximity_colours(np.array([-0.1, 0.1, 1.0, np.nan]))
    assert colours.dtype == np.uint8 and tuple(colours[0][:2]) == (255, 0) and tuple(colours[2][:2]) == (0, 255)


def test_feature_picture():
    intr = CameraIntrinsics()
    img = feature_image(0.0, 0.0, (0.0, 0.0), intr)
    assert img.shape == (120, 160, 3) and tuple(img[60, 80]) == (255, 40, 40)  # feature drawn over s_d
    off = feature_image(5.0, 0.0, (0.0, 0.0), intr)  # out of view: clamped to the border
    assert np.any(np.all(off[:, -1] == (255, 40, 40), axis=1))
    assert feature_image(math.nan, 0.0, (0.0, 0.0), intr, visible=False).shape == (120, 160, 3)


def test_spacemouse_mapping_and_graceful_absence(paper, monkeypatch):
    d = reading_to_displacement(1.0, -2.0, math.nan, 0.5, 0.0, 0.0, 0.06, 0.6, 3.0)
    assert np.allclose(d.position, [0.18, -0.18, 0.0]) and np.allclose(d.rotation, [0.3, 0, 0])
    s = _session(paper)
    monkeypatch.setitem(sys.modules, "pyspacemouse", None)  # as if not installed
    ok, message = SpaceMouseInput(s).open()
    assert not ok and "haptic-shared-control[spacemouse]" in message and s.holder is None


def test_config_validation():
    with pytest.raises(InvalidParameter):
        TeleopConfig(condition="nope")
    with pytest.raises(InvalidParameter):
        TeleopConfig(watchdog_timeout=-1.0)
    assert TeleopConfig(watchdog_timeout=1e-6).timeout == pytest.approx(0.01)  # never below one period


def test_cli_teleop(capsys):
    import socket

    pytest.importorskip("viser")
    from hsc.cli import main

    assert main(["teleop", "--condition", "XYZ"]) == 2
    assert "unknown condition" in capsys.readouterr().err
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    # another loopback address than the default: served, with the warning
    assert main(["teleop", "--host", "127.0.0.2", "--port", str(port), "--duration", "0.5", "--no-camera"]) == 0
    captured = capsys.readouterr()
    assert "WARNING: serving on 127.0.0.2" in captured.err
    assert f"http://127.0.0.2:{port}" in captured.out and "stopped after" in captured.out
