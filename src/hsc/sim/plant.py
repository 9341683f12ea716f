"""The MuJoCo plant: two velocity-controlled arms, a gripper, a conveyor and two objects (sec. IV-A).

The paper's slave side is simulated in V-REP with "velocity-controlled manipulators" and a
100 Hz control loop; here it is MuJoCo. Per control period (``SimRates.control_dt``):

1. the joint-velocity commands (rad/s) are checked and clipped to the arm's ``qdot_max``;
2. ``SimRates.substeps`` physics steps run; the servo's interpolator ramps the velocity reference
   from the previous command to this one over the period (``ServoGains.interpolate_commands``),
   reduced near a joint limit so the integrated position target lands on the limit and stops
   there; inside each step MuJoCo integrates the reference into the servo target q_ref and applies
   ``kp (q_ref - q) + kv (qdot_ref - qdot)`` plus gravity compensation and the torque feed-forward
   ``M(q) qddot_ref`` (:mod:`hsc.sim.config`); the gripper target moves to open or closed at the
   fingers' URDF speed; A-B contacts are sampled after every physics step
   (:mod:`hsc.sim.contacts`, from MuJoCo contact sensors, so no Python scan of the contact list).
   A period whose servo targets stay clear of the joint limits runs as one ``mujoco.rollout`` (a C
   loop over the steps with each step's commands preset), else step by step with Python between
   the steps; both give the same bits (docs/simulation.md, "One rollout per control period");
3. q_ref is kept within ``max_following_error`` of q, MuJoCo's warnings are checked and a
   :class:`PlantState` is returned.

The arms are the Pinocchio models of :class:`hsc.Arm` (``DualArmSystem.arm_a/arm_b``) and the
MuJoCo scene is built from the same URDF files (:mod:`hsc.sim.mjcf`, MuJoCo's URDF import); at construction the
plant checks that both give the same tool poses, so controller and plant cannot drift apart.
All poses are in the world frame (z up, floor z = 0, belt along x), SI units.
"""

from __future__ import annotations

import mujoco
import mujoco.rollout
import numpy as np

from hsc.arm import Arm
from hsc.errors import HscError, InvalidConfiguration, InvalidParameter, LayoutError, ModelError
from hsc.layout import SceneLayout, load_layout
from hsc.sim.config import ServoGains, SimRates
from hsc.sim.contacts import CONTACT_MERGE_TIME, ContactMonitor, ab_contact_bodies, geom_body_names, touches
from hsc.sim.plant_state import PlantState
from hsc.sim.scene import ArmIndex, ObjectIndex, Scene, build_scene, set_arm_configuration
from hsc.sim.servo_ramp import (
    LIMIT_MARGIN,
    all_finite,
    clear_of_limits,
    ramp_acceleration,
    servo_rows,
    within_following_error,
)
from hsc.system import DualArmSystem, system_from_layout
from hsc.validation import finite_number, nonnegative_number
from hsc.vision import CameraIntrinsics

__all__ = ["Plant", "PlantState", "ServoGains", "SimRates"]

_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_CONTACTFULL, mujoco.mjtWarning.mjWARN_CNSTRFULL, mujoco.mjtWarning.mjWARN_INERTIA)
KINEMATIC_TOLERANCE = 1e-9  # [m], [-]: largest MuJoCo-Pinocchio tool-pose difference accepted at build
_FULL_PHYSICS = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)  # a rollout's initial state
_USER_INPUTS = int(mujoco.mjtState.mjSTATE_USER)  # a rollout's per-step inputs: ctrl (first), applied forces, ...


class Plant:
    """Velocity-controlled dual-arm MuJoCo plant of a scene layout.

    ``Plant(scene=None, rates=None, *, gains=None, intrinsics=None, conveyor_speed=0.0,
    contact_merge_time=0.1, rollout=True)``:
    ``scene`` is a :class:`~hsc.system.DualArmSystem` (its arms and layout are used), a
    :class:`~hsc.layout.SceneLayout` (the arms are built from it) or None for the paper scene.
    The plant starts at the layout's ``home`` configuration if it has one, else at zero.
    ``contact_merge_time`` [s]: A-B separations shorter than this continue a collision event
    (:mod:`hsc.sim.contacts`; 0 counts every rising edge of the contact).
    ``rollout``: run a control period's physics steps as one ``mujoco.rollout`` when no servo target
    can reach a joint limit within it (the limit stop then cannot act; else step by step); False
    always steps one by one with Python between the steps. The results are identical.
    """

    def __init__(self, scene: DualArmSystem | SceneLayout | None = None, rates: SimRates | None = None, *,
                 gains: ServoGains | None = None, intrinsics: CameraIntrinsics | None = None,
                 conveyor_speed: float = 0.0, contact_merge_time: float = CONTACT_MERGE_TIME,
                 rollout: bool = True) -> None:
        if scene is None:
            scene = load_layout()
        if isinstance(scene, DualArmSystem):
            if scene.layout is None:
                raise LayoutError("the MuJoCo plant needs a DualArmSystem built from a layout (system.layout)")
            system = scene
        elif isinstance(scene, SceneLayout):
            system = system_from_layout(scene)
        else:
            raise InvalidParameter(f"Plant needs a DualArmSystem or SceneLayout, got {type(scene).__name__}")
        self.rates = rates or SimRates()
        if not isinstance(self.rates, SimRates):
            raise InvalidParameter(f"rates must be a SimRates, got {type(self.rates).__name__}")
        self.gains = gains or ServoGains()
        self.system = system
        self.arm_a: Arm = system.arm_a
        self.arm_b: Arm = system.arm_b
        assert system.layout is not None
        self.scene: Scene = build_scene(system.layout, rates=self.rates, gains=self.gains, intrinsics=intrinsics,
                                        arms=(self.arm_a, self.arm_b),
                                        grasped=system.layout.grasp_object)
        self.model: mujoco.MjModel = self.scene.model
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self._pairs = ((self.arm_a, self.scene.arm_a), (self.arm_b, self.scene.arm_b))
        for arm, index in self._pairs:
            _check_same_arm(arm, index)
        # the layout's roles ([roles]): the object A grasps ("cube" fields of PlantState) and B's target
        self._grasp, self._target = system.layout.grasp_object, system.layout.target_object
        self._cube: ObjectIndex = self.scene.objects[self._grasp]
        self._belt_top = self._support_height()
        nonnegative_number(contact_merge_time, "contact_merge_time", unit="s")
        # A-B contact events: separations shorter than contact_merge_time continue an event (hsc.sim.contacts)
        self._monitor = ContactMonitor(self.scene, round(contact_merge_time / self.rates.physics_dt))
        if not isinstance(rollout, bool):
            raise InvalidParameter(f"rollout must be a bool, got {rollout!r}")
        # the rollout records the A-B contact sensor per step; a scene without it steps one by one
        self._roller = mujoco.rollout.Rollout(nthread=0) if rollout and self.scene.ab_contact_adr >= 0 else None
        n_sub = self.rates.substeps
        self._period, self._substeps = self.rates.control_dt, n_sub  # [s], [-]: fixed by the scene's time step
        self._substep_ramp = (np.arange(n_sub) + 0.5) / n_sub  # midpoints of the substeps [-]
        self._geom_body_names = geom_body_names(self.model)
        self._ab_bodies_key = b""  # contact geom pairs of the cached A-B body list
        self._ab_bodies: tuple[tuple[str, str], ...] = ()
        self._warnings = [0] * int(mujoco.mjtWarning.mjNWARNING)  # mjData.warning counts after the last check
        self._index_plant_data()
        self._gripper_closed = False
        self._new_events = 0
        self._broken: str | None = None
        self._conveyor_speed = 0.0
        self.model.flg_surfacevel = 1
        self.set_conveyor_speed(conveyor_speed)
        self._verify_kinematics()
        configs = system.layout.configurations
        if "home" in configs:
            q_a, q_b = system.configuration("home")
        else:
            q_a = np.clip(np.zeros(self.arm_a.dof), self.arm_a.q_min, self.arm_a.q_max)
            q_b = np.clip(np.zeros(self.arm_b.dof), self.arm_b.q_min, self.arm_b.q_max)
        self.reset(q_a, q_b)

    # --- set-up ----------------------------------------------------------------------------

    def _support_height(self) -> float:
        """Belt top z [m] (the conveyor box), else the cube's resting bottom."""
        cube = self._cube
        if self.scene.conveyor_geom >= 0:
            g = self.scene.conveyor_geom
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, self.model.geom_quat[g])
            half = self.model.geom_size[g]
            return float(self.model.geom_pos[g][2] + np.abs(mat.reshape(3, 3)[2]) @ half)
        return float(cube.rest_position[2] - 0.5 * cube.size[2])

    def _verify_kinematics(self) -> None:
        """Compare MuJoCo's tool sites with Pinocchio's tool poses at two configurations."""
        d = mujoco.MjData(self.model)
        for arm, index in self._pairs:
            lo, hi = arm.sampling_bounds()  # a continuous joint: one turn
            for q in (np.clip(np.zeros(arm.dof), arm.q_min, arm.q_max), lo + 0.37 * (hi - lo)):
                set_arm_configuration(self.model, d, index, q)
                mujoco.mj_kinematics(self.model, d)
                T = arm.tool_pose(q)
                err = max(float(np.abs(d.site_xpos[index.tool_site] - T[:3, 3]).max()),
                          float(np.abs(d.site_xmat[index.tool_site].reshape(3, 3) - T[:3, :3]).max()))
                if err > KINEMATIC_TOLERANCE:
                    raise ModelError(f"MuJoCo and Pinocchio disagree on the tool pose of arm {arm.name!r} "
                                     f"by {err:.3g} at q = {q}")

    def set_conveyor_speed(self, speed: float) -> None:
        """Belt surface speed [m/s] along the belt's x axis (0: still)."""
        finite_number(speed, "conveyor speed", unit="m/s")
        g = self.scene.conveyor_geom
        if g < 0:
            if speed != 0.0:
                raise LayoutError("the layout has no box obstacle named 'belt' to move as a conveyor")
            return
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.model.geom_quat[g])
        self.model.geom_surfacevel[g, :3] = float(speed) * mat.reshape(3, 3)[:, 0]
        self.model.geom_surfacevel[g, 3:] = 0.0
        self._conveyor_speed = float(speed)
        # MuJoCo's sleeping of resting bodies (about 20 % of a physics step here: the cube and the
        # parallelepiped rest on the belt most of a trial) only while the belt is still: a moving
        # surface does not wake bodies asleep on it
        sleep = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        if speed == 0.0:
            self.model.opt.enableflags |= sleep
        else:
            self.model.opt.enableflags &= ~sleep

    # --- running -----------------------------------------------------------------------------

    def reset(self, q_a: np.ndarray, q_b: np.ndarray) -> PlantState:
        """Arms at q_a, q_b [rad] at rest, gripper open, objects at their layout poses, t = 0."""
        qs = []
        for arm, q, what in ((self.arm_a, q_a, "q_a"), (self.arm_b, q_b, "q_b")):
            q = arm.check_q(q, what)
            if np.any(q < arm.q_min - 1e-9) or np.any(q > arm.q_max + 1e-9):
                raise InvalidConfiguration(f"{what} of arm {arm.name!r} is outside the joint limits: {q}")
            qs.append(np.clip(q, arm.q_min, arm.q_max))
        m, d = self.model, self.data
        if d is not self._indexed:
            self._index_plant_data()
        mujoco.mj_resetData(m, d)
        for (_, index), q in zip(self._pairs, qs, strict=True):
            set_arm_configuration(m, d, index, q)
        mujoco.mj_forward(m, d)
        self._monitor.reset()
        self._warnings = self._warning_counts.tolist()
        self._gripper_closed = False
        self._new_events = 0
        self._broken = None
        self._v_applied = np.zeros(len(self._act_at))  # the interpolator starts at rest
        return self.state()

    def step(self, qdot_a: np.ndarray, qdot_b: np.ndarray, gripper_closed: bool = False) -> PlantState:
        """Advance one control period with joint-velocity commands (n,) [rad/s] and the gripper
        command (True: close, False: open)."""
        if self._broken:
            raise HscError(f"the plant is unusable after an earlier failure ({self._broken}); call reset()")
        if not isinstance(gripper_closed, bool | np.bool_):
            raise InvalidConfiguration(f"gripper_closed must be a bool, got {gripper_closed!r}")
        if self.data is not self._indexed:
            self._index_plant_data()
        m, T = self.model, self._period
        act, ctrl = self._act, self._ctrl
        # both arms at once, as one vector [A | B]; np.clip(v, lo, hi) is
        # np.minimum(np.maximum(v, lo), hi), and the ufuncs skip np.clip's overhead
        v = np.concatenate((self.arm_a.check_q(qdot_a, "qdot_a"), self.arm_b.check_q(qdot_b, "qdot_b")))
        v = np.minimum(np.maximum(v, self._qdot_min), self._qdot_max)
        self._gripper_closed = bool(gripper_closed)
        ctrl[self._gripper_ctrl_a] = self._gripper_close if gripper_closed else self._gripper_open
        ctrl[self._gripper_ctrl_b] = 0.0
        gains, n_sub = self.gains, self._substeps
        target_at, feedforward_at, act_at = self._target_at, self._feedforward_at, self._act_at
        q_lo, q_hi = self._q_min, self._q_max
        if gains.interpolate_commands:
            # the servo's interpolator: the velocity ramps from the previous command to this one over
            # the period (a first-order hold), so the reference's acceleration is (v - v_prev) / T, held
            # over the period, and the servo's torque feed-forward M(q) of it (ServoGains)
            v_prev = self._v_applied
            q_ref = act[act_at]
            # far from the limits (every target stays LIMIT_MARGIN inside them over the period whatever
            # MuJoCo's rounding) none of the limit stops below can act: then one rollout runs the period
            clear = self._roller is not None and clear_of_limits(
                q_ref, v_prev, v, T, self._q_min_inside, self._q_max_inside)
            if not clear:
                # near a limit the end of the ramp is lowered so the target lands on it (never reversed)
                v = np.minimum(v, np.maximum(0.0, 2.0 * (q_hi - q_ref) / T - v_prev))
                v = np.maximum(v, np.minimum(0.0, 2.0 * (q_lo - q_ref) / T - v_prev))
            applied = self._qfrc_applied
            if gains.acceleration_feedforward:
                ramp_acceleration(self._accel_full, self._qvel_at, v_prev, v, T)
                mujoco.mj_mulM(m, self.data, self._tau_full, self._accel_full)
                applied[self._qvel_at] = self._tau_full[self._qvel_at]
            # midpoint of each substep: the target advances by exactly T (v_prev + v) / 2 per period
            if clear:
                events = self._rollout_substeps(v_prev, v, held=False)
                self._v_applied = v
            else:
                v_sub = v_prev + (v - v_prev) * self._substep_ramp[:, None]
                h = T / n_sub
                events = 0
                for v_i in v_sub:
                    q_ref = act[act_at]
                    v_i = np.minimum(np.maximum(v_i, (q_lo - q_ref) / h), (q_hi - q_ref) / h)  # stop targets at limits
                    ctrl[target_at] = v_i
                    ctrl[feedforward_at] = v_i
                    events += self._monitor.advance(m, self.data, 1)
                q_ref = act[act_at]
                # a target stopped at a limit does not ramp on from the command it was stopped at
                stopped = ((q_ref >= q_hi - 1e-12) & (v > 0.0)) | ((q_ref <= q_lo + 1e-12) & (v < 0.0))
                self._v_applied = np.where(stopped, 0.0, v)
            if gains.acceleration_feedforward:
                applied[self._qvel_at] = 0.0
            self._new_events = events
        else:
            # the command held over the period (zero-order hold), no torque feed-forward
            q_ref = act[act_at]
            v = np.minimum(np.maximum(v, (q_lo - q_ref) / T), (q_hi - q_ref) / T)  # stop targets at limits
            if self._roller is not None:
                self._new_events = self._rollout_substeps(v, v, held=True)
            else:
                ctrl[target_at] = v
                ctrl[feedforward_at] = v
                self._new_events = self._monitor.advance(m, self.data, n_sub)
        self._check_health()
        e = gains.max_following_error
        within_following_error(act, self._act_at, self._qpos, self._qpos_chain_at, e, self._q_min, self._q_max)
        return self.state()

    def _rollout_substeps(self, v_prev: np.ndarray, v: np.ndarray, held: bool) -> int:
        """The period's physics steps as one ``mujoco.rollout`` (a C loop over ``mj_step``): substep i
        runs with the servo commands (target rate and velocity feed-forward of every arm joint) of the
        ramp from ``v_prev`` to ``v`` (n,) [rad/s] at its midpoint, or ``v`` when ``held`` (``servo_rows``),
        every other input of mjData as set; the A-B contact sensor is recorded per step. The new A-B events."""
        m, d = self.model, self.data
        mujoco.mj_getState(m, d, self._rollout_state0_row, _FULL_PHYSICS)
        self._rollout_warmstart0_row[:] = self._qacc_warmstart
        inputs = self._rollout_input_rows
        mujoco.mj_getState(m, d, inputs[0], _USER_INPUTS)
        servo_rows(inputs, v_prev, v, self._substep_ramp, held, self._target_at, self._feedforward_at)
        counts = self._warning_counts.tolist()
        assert self._roller is not None
        self._roller.rollout(self._rollout_models, self._rollout_datas, self._rollout_state0, self._rollout_inputs,
                             control_spec=_USER_INPUTS, skip_checks=True, nstep=len(inputs),
                             initial_warmstart=self._rollout_warmstart0, sensordata=self._rollout_sensors)
        # the rollout restarts mjData's warning counters (and stops at a warning, which _check_health reports)
        if any(counts):
            self._warning_counts += counts
        return self._monitor.count((self._rollout_ab_found > 0.0).tolist())

    def _check_health(self) -> None:
        d = self.data
        counts = self._warning_counts.tolist()
        fired: list[str] = []
        if counts != self._warnings:
            fired = [w.name for w in _WARNINGS if counts[int(w)] > self._warnings[int(w)]]
        self._warnings = counts
        if fired or not all_finite(self._qpos, self._qvel):
            self._broken = ", ".join(fired) or "non-finite state"
            raise HscError(f"MuJoCo simulation became unstable at t = {d.time:.4f} s ({self._broken}); "
                           "the plant must be reset (smaller physics step or softer gains may help)")

    def _index_plant_data(self) -> None:
        """Cached views of mjData and index arrays (slices where the addresses are evenly spaced)
        for the per-step command, servo and state code; redone if ``self.data`` is replaced."""
        d = self.data
        self._indexed = d
        self._act, self._ctrl, self._qpos, self._qvel = d.act, d.ctrl, d.qpos, d.qvel
        self._sensordata, self._qacc_warmstart, self._qfrc_applied = d.sensordata, d.qacc_warmstart, d.qfrc_applied
        self._warning_counts = d.warning.number  # a live view of mjData.warning[:].number
        a, b = self.scene.arm_a, self.scene.arm_b
        # servo commands of both arms as one vector [A | B]
        self._target_at = np.concatenate([a.target, b.target]).astype(np.intp)
        self._feedforward_at = np.concatenate([a.feedforward, b.feedforward]).astype(np.intp)
        self._qpos_chain_at = np.concatenate([a.qpos, b.qpos]).astype(np.intp)
        self._q_min = np.concatenate([a.q_min, b.q_min])
        self._q_max = np.concatenate([a.q_max, b.q_max])
        self._q_min_inside = self._q_min + LIMIT_MARGIN  # [rad] bounds of clear_of_limits
        self._q_max_inside = self._q_max - LIMIT_MARGIN
        self._qdot_max = np.concatenate([self.arm_a.qdot_max, self.arm_b.qdot_max]).astype(float)
        self._qdot_min = -self._qdot_max
        self._gripper_ctrl_a = _slice(a.gripper_target)
        self._gripper_ctrl_b = _slice(b.gripper_target)
        self._gripper_close = -a.gripper_speed
        self._gripper_open = np.array(a.gripper_speed, dtype=float)
        # state gathers: qpos [q_a | q_b | A's gripper], qvel [qdot_a | qdot_b], act [q_ref_a | q_ref_b]
        na, nb = len(a.qpos), len(b.qpos)
        self._qpos_at = np.concatenate([a.qpos, b.qpos, a.gripper_qpos]).astype(np.intp)
        self._qvel_at = np.concatenate([a.dof, b.dof]).astype(np.intp)
        self._act_at = np.concatenate([a.act, b.act]).astype(np.intp)
        self._accel_full = np.zeros(self.model.nv)  # scratch of the acceleration feed-forward
        self._tau_full = np.zeros(self.model.nv)
        self._object_names = tuple(self.scene.objects)
        # the state in one gather from [qpos | qvel | act | xmat | xpos | 0, 1]: qpos [q_a | q_b | A's
        # gripper], qvel [qdot_a | qdot_b], act [q_ref_a | q_ref_b], then the objects' poses (k, 4, 4)
        m = self.model
        self._state_sources = (d.qpos, d.qvel, d.act, d.xmat.ravel(), d.xpos.ravel(), _ZERO_ONE)
        assert np.shares_memory(self._state_sources[3], d.xmat) and np.shares_memory(self._state_sources[4], d.xpos)
        offset_qvel, offset_act, offset_xmat = m.nq, m.nq + m.nv, m.nq + m.nv + m.na
        object_poses_at = _pose_gather(m.nbody, [obj.body for obj in self.scene.objects.values()])
        self._state_at = np.concatenate((self._qpos_at, offset_qvel + self._qvel_at, offset_act + self._act_at,
                                         offset_xmat + object_poses_at.ravel()))
        # the gathered vector's parts: q_a, q_b, A's finger joints, qdot_a, qdot_b, q_ref_a, q_ref_b, the poses
        ends = np.cumsum([na, nb, len(a.gripper_qpos), na, nb, na, nb])
        self._state_parts = tuple(slice(int(lo), int(hi)) for lo, hi in zip([0, *ends[:-1]], ends, strict=True)) \
            + (slice(int(ends[-1]), None),)
        self._cube_half = tuple((0.5 * self._cube.size).tolist())
        self._cube_rest_z = float(self._cube.rest_position[2])
        fingers = a.gripper_geoms
        grip = self.scene.grip_contact_adr
        # cube_in_gripper from the sensors when each gripper link has one, else by scanning contacts
        self._grip_adr: tuple[int, ...] | None = grip if len(grip) == len(fingers) and min(grip, default=0) >= 0 \
            else None
        # rollout buffers: initial state and warm start, per-step inputs, per-step sensors (one batch)
        m, n_sub = self.model, self.rates.substeps
        self._rollout_models, self._rollout_datas = [m], [d]
        self._rollout_state0 = np.empty((1, mujoco.mj_stateSize(m, _FULL_PHYSICS)))
        self._rollout_warmstart0 = np.empty((1, m.nv))
        self._rollout_inputs = np.empty((1, n_sub, mujoco.mj_stateSize(m, _USER_INPUTS)))
        self._rollout_sensors = np.empty((1, n_sub, m.nsensordata))
        # the A-B sensor per step (a rollout runs only when the scene has the sensor)
        self._rollout_ab_found = self._rollout_sensors[0, :, self.scene.ab_contact_adr]
        self._rollout_state0_row, self._rollout_warmstart0_row = self._rollout_state0[0], self._rollout_warmstart0[0]
        self._rollout_input_rows = self._rollout_inputs[0]  # ctrl first: its columns are the actuators'

    # --- observation ---------------------------------------------------------------------------

    def state(self) -> PlantState:
        """The current :class:`PlantState`."""
        m, d = self.model, self.data
        if d is not self._indexed:
            self._index_plant_data()
        cube = self._cube
        # one gather from mjData; the fields are read-only views of this private copy
        gathered = np.concatenate(self._state_sources)[self._state_at]
        gathered.flags.writeable = False
        q_a, q_b, fingers_q, qdot_a, qdot_b, q_ref_a, q_ref_b, poses_at = self._state_parts
        T = gathered[poses_at].reshape(-1, 4, 4)
        poses = dict(zip(self._object_names, T, strict=True))
        T_cube = poses[self._grasp]
        r0, r1, r2, z = T_cube[2].tolist()
        hx, hy, hz = self._cube_half
        lowest = z - (abs(r0) * hx + abs(r1) * hy + abs(r2) * hz)  # lowest corner: z - |R_z,:| . half size
        found = self._sensordata.tolist()  # a few contact sensors, as Python floats
        if self._grip_adr is not None:
            in_gripper = len(self._grip_adr) >= 2 and all(found[i] > 0.0 for i in self._grip_adr)
        else:
            fingers = self.scene.arm_a.gripper_geoms
            in_gripper = len(fingers) >= 2 and all(touches(d, cube.geom, f) for f in fingers)
        ab_adr = self.scene.ab_contact_adr
        bodies_ab: tuple[tuple[str, str], ...] = ()
        if ab_adr < 0 or found[ab_adr] > 0.0:
            key = d.contact.geom.tobytes()  # the contacting geom pairs rarely change between periods
            if key != self._ab_bodies_key:
                self._ab_bodies_key = key
                self._ab_bodies = ab_contact_bodies(m, d, self.scene, self._geom_body_names)
            bodies_ab = self._ab_bodies
        return PlantState.from_fields({
            "t": float(d.time),
            "q_a": gathered[q_a], "q_b": gathered[q_b],
            "qdot_a": gathered[qdot_a], "qdot_b": gathered[qdot_b],
            "q_ref_a": gathered[q_ref_a], "q_ref_b": gathered[q_ref_b],
            "T_world_cube": T_cube, "T_world_parallelepiped": poses.get(self._target),
            "object_poses": poses,
            "gripper_opening": float(sum(gathered[fingers_q].tolist())),
            "gripper_closed": self._gripper_closed,
            "new_ab_contacts": self._new_events,
            "ab_contact_events": self._monitor.events,
            "ab_in_contact": self._monitor.in_contact,
            "ab_contact_bodies": bodies_ab,
            "cube_lifted_height": z - self._cube_rest_z,
            "cube_clearance": float(lowest - self._belt_top),
            "cube_in_gripper": bool(in_gripper),
            "conveyor_speed": self._conveyor_speed,
        })

    def cube_grasped_and_lifted(self, min_height: float = 0.05) -> bool:
        """:meth:`PlantState.cube_grasped_and_lifted` of the current state."""
        return self.state().cube_grasped_and_lifted(min_height)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def camera_pose(self) -> np.ndarray:
        """T_world_camera (4, 4) of B's optical frame (z forward, x right, y down) from MuJoCo."""
        T = np.eye(4)
        site = self.scene.arm_b.tool_site
        T[:3, :3] = self.data.site_xmat[site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[site]
        return T


def _check_same_arm(arm: Arm, index: ArmIndex) -> None:
    names = tuple(j.name for j in index.spec.chain)
    if arm.joint_names != names:
        raise ModelError(f"arm {arm.name!r}: Pinocchio joints {arm.joint_names} differ from the MuJoCo chain {names}")
    if not (np.allclose(arm.q_min, index.q_min) and np.allclose(arm.q_max, index.q_max)):
        raise ModelError(f"arm {arm.name!r}: joint limits of Pinocchio and MuJoCo differ")


_ZERO_ONE = np.array([0.0, 1.0])


def _pose_gather(nbody: int, bodies: list[int]) -> np.ndarray:
    """Indices (k, 4, 4) into ``[xmat (nbody, 9) | xpos (nbody, 3) | 0, 1]`` (flattened) that gather
    the homogeneous world poses of ``bodies``."""
    at = np.empty((len(bodies), 4, 4), dtype=np.intp)
    for k, body in enumerate(bodies):
        at[k, :3, :3] = 9 * body + np.arange(9).reshape(3, 3)
        at[k, :3, 3] = 9 * nbody + 3 * body + np.arange(3)
        at[k, 3] = 12 * nbody  # the 0
        at[k, 3, 3] = 12 * nbody + 1  # the 1
    return at


def _slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as an equivalent slice when its entries are evenly spaced and increasing (a slice
    indexes mjData's arrays without the cost of fancy indexing), else the index array itself."""
    index = np.asarray(index, dtype=np.intp)
    if index.size == 0:
        return index
    if index.size == 1:
        return slice(int(index[0]), int(index[0]) + 1)
    step = int(index[1] - index[0])
    if step > 0 and np.array_equal(index, index[0] + step * np.arange(index.size)):
        return slice(int(index[0]), int(index[-1]) + 1, step)
    return index
