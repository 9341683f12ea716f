"""Serial arms loaded from URDF through Pinocchio, and their per-tick kinematic snapshot.

Frames (see docs/frames-and-units.md): every quantity of :class:`ArmKinematics` is expressed in
the world frame. ``J_tool`` is the geometric Jacobian of the tool point with the linear
velocity of the tool origin first and the angular velocity second, both in world axes
(Pinocchio's LOCAL_WORLD_ALIGNED), so ``[v; w] = J_tool @ qdot``.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hsc import _arm_kernels
from hsc.errors import InvalidConfiguration, ModelError
from hsc.extras import install_hint, missing_modules
from hsc.frame_names import check_unique_links, frame_id, has_frame
from hsc.placement_rows import PlacementRows
from hsc.sphere_fit import LinkCoverage, coverage
from hsc.spheres import SphereModel, spheres_from_urdf
from hsc.urdf_model import UrdfModel
from hsc.validation import JOINT_BOUND, finite_vector, rigid_transform

log = logging.getLogger(__name__)
COVERAGE_TOLERANCE = 0.005  # [m] a link with a sampled surface point further outside its spheres is warned about


@dataclass(frozen=True, slots=True)
class ArmKinematics:
    """Everything the costs and controllers need about one arm at one configuration.

    Computed by one Pinocchio pass in :meth:`Arm.kinematics`; n = arm dof, S = sphere count.
    """

    q: np.ndarray  # (n,) [rad or m]
    T_world_tool: np.ndarray  # (4, 4)
    J_tool: np.ndarray  # (6, n) tool-point Jacobian, [v; w] in world axes
    dJ_tool_dq: np.ndarray  # (n, 6, n): dJ_tool_dq[k] = dJ_tool / dq_k
    sphere_centres: np.ndarray  # (S, 3) [m], world
    sphere_jacobians: np.ndarray  # (S, 3, n): d(centre) / dq, world
    sphere_radii: np.ndarray  # (S,) [m]
    # (6, n) the spatial Jacobian, WORLD convention: column j = (v_j, w_j), joint j's twist at the world
    # origin (the point velocity at c is v_j + w_j x c); the Hessian-vector products of H need it
    J_spatial: np.ndarray | None = None


class Arm:
    """A serial arm: Pinocchio model placed in the world, tool frame, limits and sphere model.

    Use :meth:`from_urdf`. The arm is the chain of joints from the URDF root to the tool frame;
    any other joint (gripper fingers, say) is locked at the value given in ``locked_joints``
    (default: 0 clamped into its limits). Revolute and prismatic joints with finite limits and
    continuous joints (revolute without position limits: one angle [rad], ``q_min``/``q_max``
    -inf/+inf, ``bounded`` False) are supported; the dof is whatever the chain has.
    """

    def __init__(self, model: pin.Model, tool_frame: str, spheres: SphereModel, *, name: str,
                 T_world_base: np.ndarray, flange_frame: str | None = None,
                 environment_exclude_links: tuple[str, ...] = ()) -> None:
        self.name = name
        self.T_world_base = np.array(T_world_base, dtype=float)
        self._T_base_world = np.linalg.inv(self.T_world_base)
        self.model = model
        self.data = model.createData()
        self.dof = int(model.nv)
        self.joint_names = tuple(model.names[i] for i in range(1, model.njoints))
        self.q_min = np.array(model.lowerPositionLimit, dtype=float)
        self.q_max = np.array(model.upperPositionLimit, dtype=float)
        # (n,) False for a continuous joint: no position limit, so no h_J term and no braking before one
        self.bounded = np.isfinite(self.q_min) & np.isfinite(self.q_max)
        self.qdot_max = np.array(model.velocityLimit, dtype=float)
        self.tool_frame = tool_frame
        self._tool_id = self._frame_id(tool_frame)
        self._tool_joint = int(model.frames[self._tool_id].parentJoint)
        self.flange_frame = flange_frame
        self._flange_id = self._frame_id(flange_frame) if flange_frame else None
        self.sphere_model = spheres
        self.urdf: UrdfModel | None = None
        # per-joint command limits [rad/s^2], [rad/s^3] from the layout's joint_limits (None: ControlParams')
        self.acceleration_max: np.ndarray | None = None
        self.jerk_max: np.ndarray | None = None
        self.environment_auto_excluded: dict[str, int] = {}  # link -> spheres left out of h_E (hsc.floor_contact)
        self.sphere_coverage: dict[str, LinkCoverage] = {}
        self._attach_spheres(spheres, environment_exclude_links)
        self._bind_pinocchio_buffers()

    # --- construction ---------------------------------------------------------------------

    @classmethod
    def from_urdf(cls, path: str | Path | UrdfModel, *, tool_frame: str, base_pose: np.ndarray | None = None,
                  spheres: SphereModel | str | Path | None = None, name: str | None = None,
                  flange_frame: str | None = None, locked_joints: dict[str, float] | None = None,
                  sphere_spacing: float = 1.0, default_link_radius: float = 0.05,
                  sphere_resolution: float = 0.03, coverage_tolerance: float = COVERAGE_TOLERANCE,
                  environment_exclude_links: tuple[str, ...] = (),
                  joint_limits: dict[str, dict[str, float]] | None = None) -> Arm:
        """Load any serial arm from a URDF file.

        Args:
            path: URDF file, or an already read :class:`~hsc.urdf_model.UrdfModel` (e.g. one with a
                gripper mounted by :mod:`hsc.tool_mount`).
            tool_frame: name of the tool frame (a link or fixed-joint frame of the URDF).
            base_pose: T_world_base (4x4); identity by default.
            spheres: a sphere model, a sphere TOML file, or None to generate one from the
                URDF's collision geometry (see hsc.spheres for the rule).
            name: label of the arm (default: the URDF robot name).
            flange_frame: optional frame reported by :meth:`flange_pose`.
            locked_joints: values [rad or m] of joints off the root-to-tool chain.
            sphere_spacing, default_link_radius, sphere_resolution: sphere-generation rule
                parameters (hsc.spheres; ``sphere_resolution`` [m] for meshes).
            coverage_tolerance: [m] after loading, each link's collision surface is sampled and a
                link with a point further than this outside its spheres is logged as a warning
                (``arm.sphere_coverage`` holds the figures).
            environment_exclude_links: links whose spheres are left out of the environment cost
                (e.g. fingers that must touch what lies on the belt). Base-link spheres never
                enter it: they cannot move.
            joint_limits: per joint ``{"velocity": .., "effort": ..}`` [rad/s or m/s, N m or N]
                replacing the URDF's (or supplying them where the URDF has none).
        """
        if isinstance(path, UrdfModel):
            urdf, path = path, Path(path.where)
        else:
            path = Path(path)
            urdf = UrdfModel.load(path)
        check_unique_links(urdf.links, str(path))
        text, continuous = _continuous_as_revolute(urdf)
        try:
            full = pin.buildModelFromXML(text)
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
            raise ModelError(f"Pinocchio cannot build a model from {path}: {exc}") from exc
        model = _reduce_to_tool_chain(full, tool_frame, locked_joints or {}, str(path))
        _unbound(model, continuous)
        _override_limits(model, joint_limits or {}, str(path))
        rate_limits = _rate_limits(model, joint_limits or {})
        _check_serial(model, str(path))
        if base_pose is None:
            base_pose = np.eye(4)
        base_pose = rigid_transform(base_pose, "base_pose")
        _place_base(model, base_pose)
        if spheres is None:
            sphere_model = _generated(urdf, sphere_spacing, default_link_radius, sphere_resolution)
        elif isinstance(spheres, SphereModel):
            sphere_model = spheres
        else:
            sphere_model = SphereModel.load(spheres)
        arm = cls(model, tool_frame, sphere_model, name=name or urdf.name,
                  T_world_base=base_pose, flange_frame=flange_frame,
                  environment_exclude_links=tuple(environment_exclude_links))
        arm.urdf = urdf
        arm.acceleration_max, arm.jerk_max = rate_limits
        if missing_modules("sim"):  # the geometry reader is MuJoCo's ([sim] extra)
            log.info("arm %s: sphere coverage not checked (needs %s)", arm.name, install_hint("sim"))
        else:
            arm.sphere_coverage = check_coverage(urdf, sphere_model, coverage_tolerance, arm.name)
        return arm

    def _frame_id(self, frame: str) -> int:
        return frame_id(self.model, frame, f"arm {self.name!r}")  # a link's frame before a joint's (hsc.frame_names)

    def _attach_spheres(self, spheres: SphereModel, exclude: tuple[str, ...]) -> None:
        model = self.model
        joints, centres, radii, env, links = [], [], [], [], []
        for ls in spheres.links:
            if not has_frame(model, ls.link):
                raise ModelError(f"sphere model names link {ls.link!r}, which arm {self.name!r} lacks")
            frame = model.frames[frame_id(model, ls.link, f"arm {self.name!r}: sphere model")]
            M = frame.placement.homogeneous
            joint = int(frame.parentJoint)
            if joint == 0:  # fixed to the world: pre-apply the base pose (oMi[0] is identity)
                M = self.T_world_base @ M
            local = ls.centres @ M[:3, :3].T + M[:3, 3]
            joints += [joint] * len(ls.radii)
            centres.append(local)
            radii.append(ls.radii)
            env += [joint != 0 and ls.link not in exclude] * len(ls.radii)
            links += [ls.link] * len(ls.radii)
        for link in exclude:
            if link not in links:
                raise ModelError(f"environment_exclude_links names {link!r}, which has no spheres")
        self.sphere_joint = np.array(joints, dtype=int)  # (S,) Pinocchio joint id, 0 = base
        self.sphere_local = np.vstack(centres)  # (S, 3) in the parent joint frame
        self.sphere_radii = np.concatenate(radii)  # (S,)
        self.sphere_links = tuple(links)
        self.sphere_in_environment = np.array(env, dtype=bool)  # (S,)
        # velocity columns that move each sphere (serial chain: joints up to its parent joint)
        self._sphere_cols = np.array([model.idx_vs[j] + model.nvs[j] if j > 0 else 0 for j in joints])
        self._tool_cols = int(model.idx_vs[self._tool_joint] + model.nvs[self._tool_joint])

    def _bind_pinocchio_buffers(self) -> None:
        """What each Pinocchio pass leaves in ``self.data``, read without a Python call per joint.

        The placements of every joint (data.oMi) and of the tool frame (data.oMf) as (count, 12)
        rows (:class:`hsc.placement_rows.PlacementRows`) and the spatial Jacobian data.J (6, n) are views of
        Pinocchio's own buffers when the binding hands views out, else copied after each pass. A
        view needs no copying: a pass overwrites those buffers in place. The views do not keep
        ``self.data`` alive; the arm does, and never replaces it.
        """
        data = self.data
        self._joint_rows = PlacementRows(data, "oMi", 0, self.model.njoints)
        self._tool_rows = PlacementRows(data, "oMf", self._tool_id, 1)
        self._tool_row = self._tool_rows.rows[0]  # (12,)
        J = np.asarray(data.J)
        self._J_live = None if J.flags.owndata else J.reshape(6, self.dof)

    # --- validation ------------------------------------------------------------------------

    def check_q(self, q: np.ndarray, what: str = "q") -> np.ndarray:
        """``q`` [rad or m] as a new float (n,) array of real entries within ``JOINT_BOUND`` (1000 rad or m;
        hsc.validation), or InvalidConfiguration naming the problem."""
        return finite_vector(q, self.dof, f"{what} of arm {self.name!r}", bound=JOINT_BOUND)

    # --- kinematics --------------------------------------------------------------------------

    def kinematics(self, q: np.ndarray) -> ArmKinematics:
        """One Pinocchio pass: tool pose, tool Jacobian and its q-derivative, sphere centres and
        Jacobians, all in the world frame."""
        q = self.check_q(q)  # a new array: the snapshot owns it
        J_spatial, hessian = self._pinocchio_pass(q)
        T_world_tool, J_tool, dJ_tool_dq, centres, sphere_J = _arm_kernels.tool_and_spheres(
            J_spatial, hessian, self._tool_row, self._tool_cols, self._joint_rows.rows, self.sphere_joint,
            self.sphere_local, self._sphere_cols)
        return ArmKinematics(q, T_world_tool, J_tool, dJ_tool_dq, centres, sphere_J, self.sphere_radii,
                             J_spatial.copy())  # J_spatial may be a view of Pinocchio's buffer

    def kinematics_many(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arrays of :meth:`kinematics` at every row of ``Q`` (m, n), stacked: (q (m, n), J_tool
        (m, 6, n), dJ_tool_dq (m, n, 6, n), sphere_centres (m, S, 3), sphere_jacobians (m, S, 3, n)),
        each row equal to that configuration's snapshot to the last bit. One Pinocchio pass per row,
        each followed by the compiled post-processing into its row (the controller's difference steps,
        hsc.control.stiffness)."""
        Q = np.array(Q, dtype=float)  # a new array: the result owns it
        if Q.ndim != 2 or Q.shape[1] != self.dof:
            raise InvalidConfiguration(f"configurations of arm {self.name!r} must be an (m, {self.dof}) array, "
                                       f"got shape {Q.shape}")
        m, n = Q.shape
        if not math.isfinite(sum(Q.ravel().tolist())):  # a sum is finite only if every entry is
            for row in Q:
                self.check_q(row)  # the offending row's message (or an overflowing sum: fine)
        S = self.sphere_local.shape[0]
        J_tool, dJ_tool_dq = np.zeros((m, 6, n)), np.zeros((m, n, 6, n))
        centres, sphere_J = np.empty((m, S, 3)), np.zeros((m, S, 3, n))
        for k in range(m):
            J_spatial, hessian = self._pinocchio_pass(Q[k])
            _arm_kernels.tool_and_spheres_into(J_spatial, hessian, self._tool_row, self._tool_cols,
                                               self._joint_rows.rows, self.sphere_joint, self.sphere_local,
                                               self._sphere_cols, J_tool[k], dJ_tool_dq[k], centres[k], sphere_J[k])
        return Q, J_tool, dJ_tool_dq, centres, sphere_J

    def _pinocchio_pass(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio at a checked q: (J_spatial (6, n) WORLD convention, the tool joint's raw kinematic
        Hessian buffer (n * n * 6,)); the joints' and the tool's placement rows refreshed. J_spatial
        may be a view of Pinocchio's buffer, valid until the next pass."""
        model, data = self.model, self.data
        # with q, this runs computeJointJacobians first (forward kinematics, the spatial Jacobian data.J)
        pin.computeJointKinematicHessians(model, data, q)
        pin.updateFramePlacement(model, data, self._tool_id)
        # (6, n) WORLD convention: [v at world origin; w]; the binding hands a 1-dof arm's back as (6,)
        J_spatial = self._J_live if self._J_live is not None else np.asarray(data.J).reshape(6, self.dof)
        # Pinocchio's binding hands the Hessian tensor back with its buffer in (k, column, row)
        # order: d J_spatial[row, col] / dq_k (checked against finite differences by the tests).
        hessian = pin.getJointKinematicHessian(model, data, self._tool_joint, pin.WORLD)
        self._joint_rows.refresh()
        self._tool_rows.refresh()
        return J_spatial, np.ascontiguousarray(hessian).ravel()

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """T_world_frame (4x4) of any frame of the arm."""
        q = self.check_q(q)
        fid = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].homogeneous.copy()

    def tool_pose(self, q: np.ndarray) -> np.ndarray:
        """T_world_tool (4x4)."""
        return self.frame_pose(q, self.tool_frame)

    def flange_pose(self, q: np.ndarray) -> np.ndarray:
        """T_base_flange (4x4) in the arm's own base frame (ViSP's fMe for the Vipers)."""
        if self.flange_frame is None:
            raise ModelError(f"arm {self.name!r} was built without a flange_frame")
        return self._T_base_world @ self.frame_pose(q, self.flange_frame)

    @property
    def tool_columns(self) -> int:
        """How many leading chain joints move the tool point (the rest of J_tool is zero)."""
        return self._tool_cols

    @property
    def sphere_columns(self) -> np.ndarray:
        """(S,) how many leading chain joints move each sphere centre."""
        return self._sphere_cols

    def joint_range(self) -> np.ndarray:
        """q_max - q_min, (n,) (inf for a continuous joint)."""
        return self.q_max - self.q_min

    def sampling_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) (n,): the joint limits, [-pi, pi] for a continuous joint (one turn)."""
        return np.where(self.bounded, self.q_min, -math.pi), np.where(self.bounded, self.q_max, math.pi)

    def mid_configuration(self) -> np.ndarray:
        """Centre of each joint's range (0 for a continuous joint), (n,)."""
        lo, hi = self.sampling_bounds()
        return 0.5 * (lo + hi)

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Uniform sample inside the limits, ``margin`` (fraction of each range) away from them;
        a continuous joint is sampled over one turn [-pi, pi]."""
        lo, hi = self.sampling_bounds()
        span = hi - lo
        return rng.uniform(lo + margin * span, hi - margin * span)


_GENERATED: dict[tuple[str, int, float, float, float], SphereModel] = {}


def _generated(urdf: UrdfModel, spacing: float, radius: float, resolution: float) -> SphereModel:
    """Generated sphere model, memoised per URDF text and rule parameters (fitting meshes takes ~1 s)."""
    key = (urdf.where, hash(urdf.text), spacing, radius, resolution)
    if key not in _GENERATED:
        _GENERATED[key] = spheres_from_urdf(urdf, spacing, radius, resolution).model
    return _GENERATED[key]


def check_coverage(urdf: UrdfModel, spheres: SphereModel, tolerance: float = COVERAGE_TOLERANCE,
                   name: str = "") -> dict[str, LinkCoverage]:
    """Sample every link's collision surface against its spheres; warn (logging) above ``tolerance`` [m]."""
    report = coverage(urdf.link_shapes_cached, {ls.link: (ls.centres, ls.radii) for ls in spheres.links})
    for link, c in report.items():
        if c.worst_outside > tolerance:
            log.warning("arm %s: link %s: %.0f %% of its sampled collision surface is outside its spheres, "
                        "up to %.1f mm (tolerance %.1f mm)", name or urdf.name, link, 100 * c.outside_share,
                        1000 * c.worst_outside, 1000 * tolerance)
    return report


def _reduce_to_tool_chain(model: pin.Model, tool_frame: str, locked: dict[str, float], where: str) -> pin.Model:
    if not has_frame(model, tool_frame):
        names = sorted({f.name for f in model.frames if f.name != "universe"})
        raise ModelError(f"{where}: tool frame {tool_frame!r} not found; frames: {', '.join(names)}")
    tool_joint = model.frames[frame_id(model, tool_frame, f"{where}: tool frame")].parentJoint
    chain = set(model.supports[tool_joint])
    for name in locked:
        if not model.existJointName(name):
            raise ModelError(f"{where}: locked joint {name!r} does not exist")
    to_lock = [j for j in range(1, model.njoints) if j not in chain]
    if not to_lock:
        return model
    q_ref = pin.neutral(model)
    for j in to_lock:
        name = model.names[j]
        if model.nqs[j] != 1:
            raise ModelError(f"{where}: cannot lock joint {name!r} (multi-dof joint)")
        lo, hi = model.lowerPositionLimit[model.idx_qs[j]], model.upperPositionLimit[model.idx_qs[j]]
        value = float(locked.get(name, min(max(0.0, lo), hi)))
        if not math.isfinite(value):
            raise ModelError(f"{where}: locked value of {name!r} is not finite")
        q_ref[model.idx_qs[j]] = value
    # Pinocchio's reduction finds frames by their names alone: a name a link shares with a joint (the
    # SO-100's joint and link "gripper") stops it, so such frames carry a marked name meanwhile
    marked = _mark_shared_names(model)
    reduced = pin.buildReducedModel(model, to_lock, q_ref)
    _unmark_names(reduced, marked)
    return reduced


def _mark_shared_names(model: pin.Model) -> dict[str, str]:
    """Every frame that is not a link's and shares its name with another frame renamed ``<name>#<type>``
    (a joint frame's joint too), in place; returns marked name -> name."""
    counts: dict[str, int] = {}
    for frame in model.frames:
        counts[frame.name] = counts.get(frame.name, 0) + 1
    marked: dict[str, str] = {}
    for i, frame in enumerate(model.frames):
        if counts[frame.name] > 1 and frame.type != pin.FrameType.BODY:
            name = f"{frame.name}#{str(frame.type).rsplit('.', 1)[-1].lower()}"
            marked[name] = frame.name
            if frame.type == pin.FrameType.JOINT and model.names[frame.parentJoint] == frame.name:
                model.names[frame.parentJoint] = name
            frame.name = name
            model.frames[i] = frame
    return marked


def _unmark_names(model: pin.Model, marked: dict[str, str]) -> None:
    for i, frame in enumerate(model.frames):
        if frame.name in marked:
            frame.name = marked[frame.name]
            model.frames[i] = frame
    for j in range(model.njoints):
        if model.names[j] in marked:
            model.names[j] = marked[model.names[j]]


def _continuous_as_revolute(urdf: UrdfModel) -> tuple[str, tuple[str, ...]]:
    """The URDF text for Pinocchio with every continuous joint made a revolute one, and their names.

    Pinocchio builds a continuous joint as an unbounded revolute with q = (cos, sin) (nq = 2,
    nv = 1); hsc keeps one angle per joint (q and qdot of size n), so the joint is read as a
    revolute with placeholder limits, replaced by -inf/+inf after the build (:func:`_unbound`).
    """
    continuous = tuple(j.name for j in urdf.joints() if j.type == "continuous")
    if not continuous:
        return urdf.text, ()
    root = urdf.element_tree()
    for element in root.findall("joint"):
        if element.get("name") in continuous:
            element.set("type", "revolute")
            limit = element.find("limit")
            if limit is None:
                limit = ET.SubElement(element, "limit")
            limit.set("lower", f"{-_PLACEHOLDER_LIMIT}")
            limit.set("upper", f"{_PLACEHOLDER_LIMIT}")
            limit.attrib.setdefault("effort", "0")  # Pinocchio's reader wants them; 0 = not given
            limit.attrib.setdefault("velocity", "0")
    return ET.tostring(root, encoding="unicode"), continuous


_PLACEHOLDER_LIMIT = 1e6  # [rad] position limit of a continuous joint while Pinocchio builds it


def _unbound(model: pin.Model, continuous: tuple[str, ...]) -> None:
    """Position limits of the continuous joints on the chain to -inf/+inf (velocity and effort
    limits as the URDF gives them; a missing one reads 0 and must come from the layout)."""
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for name in continuous:
        if model.existJointName(name):
            i = model.idx_qs[model.getJointId(name)]
            lower[i], upper[i] = -math.inf, math.inf
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper


def _override_limits(model: pin.Model, limits: dict[str, dict[str, float]], where: str) -> None:
    """Velocity and effort limits of the layout into the model (joints off the chain are ignored:
    they are the plant's, hsc.sim.mjcf)."""
    for name, values in limits.items():
        if not model.existJointName(name):
            continue
        j = model.getJointId(name)
        for key, vector in (("velocity", "velocityLimit"), ("effort", "effortLimit")):
            if key in values:
                array = getattr(model, vector).copy()
                array[model.idx_vs[j]] = float(values[key])
                setattr(model, vector, array)


def _rate_limits(model: pin.Model, limits: dict[str, dict[str, float]]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(acceleration, jerk) (n,) when ``limits`` give them for every joint of the chain, else None."""
    names = [model.names[j] for j in range(1, model.njoints)]
    out: list[np.ndarray | None] = []
    for key in ("acceleration", "jerk"):
        values = [limits.get(name, {}).get(key) for name in names]
        out.append(np.array(values, dtype=float) if all(v is not None for v in values) else None)
    return out[0], out[1]


def _check_serial(model: pin.Model, where: str) -> None:
    if model.nv == 0:
        raise ModelError(f"{where}: the chain to the tool frame has no moving joint")
    for j in range(1, model.njoints):
        name = model.names[j]
        if model.nqs[j] != 1 or model.nvs[j] != 1:
            raise ModelError(
                f"{where}: joint {name!r} has nq={model.nqs[j]}, nv={model.nvs[j]}; only revolute, "
                "continuous and prismatic joints are supported")
        if model.parents[j] != j - 1:
            raise ModelError(f"{where}: joint {name!r} does not continue a serial chain")
    lo, hi, vel = model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit
    for i in range(model.nv):
        name = model.names[i + 1]
        unbounded = lo[i] == -math.inf and hi[i] == math.inf  # a continuous joint (_unbound)
        if not (unbounded or (np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] < hi[i])):
            raise ModelError(f"{where}: joint {name!r} needs finite limits lower < upper, got {lo[i]}, {hi[i]}")
        if not (np.isfinite(vel[i]) and vel[i] > 0):
            hint = "joint_limits = { " + name + " = { velocity = ... } } in the layout's arm table"
            raise ModelError(f"{where}: joint {name!r} needs a velocity limit > 0, got {vel[i]} (give it: {hint})")


def _place_base(model: pin.Model, T_world_base: np.ndarray) -> None:
    """Re-root the model in the world: everything Pinocchio returns is then in world frame."""
    M = pin.SE3(T_world_base[:3, :3].copy(), T_world_base[:3, 3].copy())
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = M * model.jointPlacements[j]
