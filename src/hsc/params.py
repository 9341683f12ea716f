"""Validated parameter dataclasses of the constraint cost H (paper eqs 3-6) and their TOML form.

Every field carries its unit in the comment; every constructor checks ranges and raises
:class:`~hsc.errors.InvalidParameter` naming the parameter and its valid range. The defaults
and the reasoning behind them are in docs/parameters.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from hsc.devices.profiles import DeviceProfile, device_profile
from hsc.errors import InvalidParameter
from hsc.toml_io import read_toml
from hsc.validation import is_real, require_range, show
from hsc.validation import require_positive as require_positive  # still importable here (older imports)

T = TypeVar("T")

# the names of ControlParams.autonomy; hsc.control.autonomy defines each level under these names
AUTONOMY_LEVEL_NAMES = ("none", "pointing", "pointing+roll", "pointing+approach", "pointing+roll+approach")


@dataclass(frozen=True)
class Range:
    """The closed interval ``[lo, hi]`` a parameter must lie in (each entry of a tuple parameter).

    The one place of the parameters' ranges: the dataclasses check them, parameter files and the
    teleop page's sliders (hsc.teleop.tuning) go through the dataclasses and read them. The
    reason for every bound is in docs/parameters.md ("Valid ranges").
    """

    lo: float
    hi: float
    unit: str = ""
    integer: bool = False

    def __str__(self) -> str:
        return f"[{self.lo:g}, {self.hi:g}]" + (f" {self.unit}" if self.unit else "")

    def check(self, owner: str, name: str, value: object) -> None:
        """Raise InvalidParameter naming ``owner.name`` and the range unless ``value`` is in it."""
        kind = "an integer" if self.integer else "a number"
        ok_type = isinstance(value, int) and not isinstance(value, bool) if self.integer else is_real(value)
        if not ok_type:
            raise InvalidParameter(f"{owner}.{name} must be {kind} in {self}, got {show(value)}")
        # ints compare exactly (math.isfinite would overflow on a 400-digit one); NaN fails both comparisons
        if not (self.lo <= value <= self.hi) or (isinstance(value, float) and not math.isfinite(value)):  # type: ignore[operator]
            raise InvalidParameter(f"{owner}.{name} must be in {self}, got {show(value)}")


def check_ranges(obj: Any) -> None:
    """Check every field of a parameter dataclass: those in its ``RANGES`` against their range,
    booleans to be booleans, nested parameter tables to be of their class."""
    owner = type(obj).__name__
    for f in fields(obj):
        value = getattr(obj, f.name)
        if f.type == "bool" and not isinstance(value, bool):
            raise InvalidParameter(f"{owner}.{f.name} must be true or false, got {show(value)}")
        table = globals().get(f.type) if isinstance(f.type, str) and f.type.endswith("Params") else None
        if table is not None and not isinstance(value, table):
            raise InvalidParameter(f"{owner}.{f.name} must be a {f.type}, got {value!r}")
    for name, rng in getattr(obj, "RANGES", {}).items():
        value = getattr(obj, name)
        if isinstance(value, tuple):
            for i, v in enumerate(value):
                rng.check(owner, f"{name}[{i}]", v)
        else:
            rng.check(owner, name, value)


# shared by the barrier terms: the shape parameters of eqs 3-5 (docs/parameters.md, "Valid ranges")
_ALPHA = Range(0.1, 1000.0, "1/unit")
_BETA = Range(0.1, 3.0)
_FLOOR = Range(1e-6, 0.05, "unit")


@dataclass(frozen=True)
class BarrierParams:
    """Shape of one barrier term ``rho * exp(-alpha * x) * x**(-beta)`` (paper eqs 3-5).

    Below ``floor`` (x in the term's own unit) the barrier continues as its tangent line at
    ``floor``, so values and gradients stay finite at and beyond a constraint (docs/parameters.md).
    """

    rho: float  # [J * unit**beta]
    alpha: float  # [1/unit]
    beta: float  # [-]
    floor: float  # [unit]

    RANGES: ClassVar[Mapping[str, Range]] = {"rho": Range(1e-6, 10.0, "J unit^beta"), "alpha": _ALPHA,
                                             "beta": _BETA, "floor": _FLOOR}

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class JointLimitParams(BarrierParams):
    """h_J (eq 3). With ``normalised`` the distance to a limit is a fraction of the joint range."""

    rho: float = 0.1  # [J]
    alpha: float = 30.0  # [1/range] ([1/rad] or [1/m] when not normalised)
    beta: float = 1.0
    floor: float = 1.0e-3  # [fraction of range] ([rad] or [m] when not normalised)
    normalised: bool = True

    RANGES: ClassVar[Mapping[str, Range]] = {"rho": Range(1e-6, 10.0, "J"), "alpha": Range(0.1, 1000.0, "1/range"),
                                             "beta": _BETA, "floor": Range(1e-6, 0.05, "range")}


@dataclass(frozen=True)
class SingularityParams(BarrierParams):
    """h_S (eq 4) on the manipulability w = product of the singular values of Gamma J
    (= |det(Gamma J)| for 6 dof, sqrt(det(Gamma J J^T Gamma)) for more).

    Gamma = diag(gamma_linear * I3, gamma_angular * I3) weighs the translational rows [1/m]
    against the rotational ones [-].
    """

    rho: float = 1.0e-3  # [J]
    alpha: float = 60.0  # [1/w]
    beta: float = 1.0
    floor: float = 1.0e-4  # [w]
    gamma_linear: float = 2.0  # [1/m]
    gamma_angular: float = 1.0  # [-]

    RANGES: ClassVar[Mapping[str, Range]] = {"rho": Range(1e-6, 1.0, "J"), "alpha": Range(0.1, 1000.0, "1/w"),
                                             "beta": _BETA, "floor": Range(1e-6, 0.05, "w"),
                                             "gamma_linear": Range(0.1, 100.0, "1/m"),
                                             "gamma_angular": Range(0.1, 10.0)}


@dataclass(frozen=True)
class CollisionParams(BarrierParams):
    """h_C (eq 5) over all A-B sphere pairs; x = centre distance minus radii [m]."""

    rho: float = 0.02  # [J m]
    alpha: float = 20.0  # [1/m]
    beta: float = 1.0
    floor: float = 1.0e-3  # [m]

    RANGES: ClassVar[Mapping[str, Range]] = {"rho": Range(1e-6, 1.0, "J m"), "alpha": Range(0.1, 1000.0, "1/m"),
                                             "beta": _BETA, "floor": Range(1e-6, 0.05, "m")}


@dataclass(frozen=True)
class EnvironmentParams(BarrierParams):
    """h_E: same form as eq 5 between each arm's spheres and static obstacles [m]."""

    rho: float = 2.0e-3  # [J m]
    alpha: float = 60.0  # [1/m]
    beta: float = 1.0
    floor: float = 1.0e-3  # [m]

    RANGES: ClassVar[Mapping[str, Range]] = {"rho": Range(1e-6, 1.0, "J m"), "alpha": Range(0.1, 1000.0, "1/m"),
                                             "beta": _BETA, "floor": Range(1e-6, 0.05, "m")}


@dataclass(frozen=True)
class SelfCollisionParams(BarrierParams):
    """Optional self-collision of each arm (off by default): sphere pairs whose parent joints are
    at least ``min_joint_gap`` apart along the chain."""

    rho: float = 0.02  # [J m]
    alpha: float = 20.0  # [1/m]
    beta: float = 1.0
    floor: float = 1.0e-3  # [m]
    enabled: bool = False
    min_joint_gap: int = 3

    RANGES: ClassVar[Mapping[str, Range]] = {**CollisionParams.RANGES, "min_joint_gap": Range(1, 20, "joints", True)}


@dataclass(frozen=True)
class CostParams:
    """Parameters of every term of H."""

    joint_limits: JointLimitParams = field(default_factory=JointLimitParams)
    singularity: SingularityParams = field(default_factory=SingularityParams)
    collision: CollisionParams = field(default_factory=CollisionParams)
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    self_collision: SelfCollisionParams = field(default_factory=SelfCollisionParams)
    use_environment: bool = True

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class ControlParams:
    """Gains and thresholds of the control laws (eqs 7-17); names follow the paper.

    As in the paper, k_A1 and k_A2 serve both shared-control phases: near the object (eq 11)
    k_A1 aligns the gripper and k_A2 scales the operator's null-space input; far (eq 13) k_A1
    scales the operator's translation and k_A2 the autonomous descent of H. Passivity (section
    III) needs k_M = k_A (teleoperation), k_M = k_A2 (near) and k_M = k_A1 (far): the defaults
    make all four equal.
    """

    k_A: float = 2.0  # eq 8, master -> gripper velocity scale [-]
    k_A1: float = 2.0  # eq 11 alignment [1/s]; eq 13 operator translation scale [-]
    k_A2: float = 2.0  # eq 11 operator null-space scale [-]; eq 13 H descent [rad/(s N m)]
    k_B1: float = 1.0  # eq 7 visual servoing [1/s]
    k_B2: float = 0.2  # eq 7 null-space descent of H [rad^2/(s J)]; 0 = arm B still
    k_M: float = 2.0  # eqs 15-17 force cue gain [-]
    d_th: float = 0.20  # near/far switching distance gripper-object [m]
    hysteresis: float = 0.02  # width of the switching band around d_th [m]
    damping_threshold: float = 0.02  # sigma_min of J below which the inverse is damped [-]
    damping_max: float = 0.05  # largest damping factor lambda [-]
    feature_desired: tuple[float, float] = (0.0, 0.0)  # s_d, normalised image coordinates [-]
    # d0 [m]: closer than this to the object the orbit directions n3, n4 of eq 12 (and so the cue of eq 16
    # along them) are scaled by d/d0, which bounds their 1/d rotation rate; 0 = eq 12 as printed
    orbit_distance: float = 0.0
    # [m]: closer than this the object counts as in the gripper: eq 11's alignment pauses and the operator
    # translates (A_TARGET_TOO_CLOSE, k_A2 S T u_m); the bearing of eq 9 is undefined below 1 mm anyway
    hold_distance: float = 1.0e-3
    # Joint acceleration [rad/s^2] and jerk [rad/s^3] limits per joint of each arm's command, enforced at the
    # control rate by one common scale factor per arm (hsc.control.limits; docs/control.md, "Joint
    # acceleration and jerk limits"). The Viper datasheets give no accelerations: base joints 1-3 take the
    # Panda's smallest figure (joint 2, 7.5 rad/s^2), the wrist its joint-5 figure (15 rad/s^2); jerk is the
    # Panda's figure / 10 (3750 -> 375, 7500 -> 750), which a 1 kHz interpolator of 100 Hz commands needs.
    # Off with limit_joint_rates = false (the laws as printed).
    limit_joint_rates: bool = True
    # Shared control yields to the joint limits (hsc.control.joint_limit_yield; docs/control.md, "Yielding to
    # the joint limits", a deviation from the paper): where the rate limiter would cap a joint of arm A before
    # its limit, the command is solved again with the operator's part first and the autonomous part in what is
    # left (saturation in the null space). Needs limit_joint_rates; false: the laws as printed.
    joint_limit_yield: bool = True
    acceleration_limit_a: tuple[float, ...] = (7.5, 7.5, 7.5, 15.0, 15.0, 15.0)
    acceleration_limit_b: tuple[float, ...] = (7.5, 7.5, 7.5, 15.0, 15.0, 15.0)
    jerk_limit_a: tuple[float, ...] = (375.0, 375.0, 375.0, 750.0, 750.0, 750.0)
    jerk_limit_b: tuple[float, ...] = (375.0, 375.0, 375.0, 750.0, 750.0, 750.0)
    # Sampled-passivity bound of the haptic channel (hsc.control.stiffness; docs/control.md, "The limit cycle
    # near the cube"): the stiffness of H rendered through the cue, in master coordinates, is kept below
    # b / T, b the damping the handle is known to have, T the control period. Law and cue are scaled by the
    # same master-side map, so eqs 21-23 keep their skew-symmetric interconnection. Off: stiffness_bound = false.
    stiffness_bound: bool = True
    handle_damping: float = 2.0  # [N s/m] b of the translations (the simulated master's own damping)
    handle_rotational_damping: float = 0.02  # [N m s/rad] b of the rotations
    # Autonomy level near the object (hsc.control.autonomy; docs/control.md, "Autonomy levels"): which DoF of
    # the gripper the autonomous law takes besides none/pointing: "none" (eq 8 near the object), "pointing"
    # (the paper's eq 11), "pointing+roll", "pointing+approach", "pointing+roll+approach"
    autonomy: str = "pointing"
    roll_symmetry: int = 4  # [-] m: the object looks the same after a turn of 2 pi / m about the approach (cube: 4)
    approach_distance: float = 0.0  # [m] d_a, the bearing distance the autonomous approach drives d to
    approach_speed: float = 0.10  # [m/s] v_a, the autonomous approach's largest speed

    _GAIN: ClassVar[Range] = Range(0.01, 10.0)
    RANGES: ClassVar[Mapping[str, Range]] = {
        "k_A": _GAIN, "k_A1": _GAIN, "k_A2": _GAIN, "k_M": _GAIN,
        "k_B1": Range(0.01, 100.0, "1/s"), "k_B2": Range(0.0, 10.0, "rad^2/(s J)"),
        "d_th": Range(0.01, 1.0, "m"), "hysteresis": Range(0.0, 0.5, "m"),
        "damping_threshold": Range(1e-6, 1.0), "damping_max": Range(1e-6, 1.0),
        "feature_desired": Range(-10.0, 10.0), "orbit_distance": Range(0.0, 1.0, "m"),
        "hold_distance": Range(1e-3, 1.0, "m"),
        "acceleration_limit_a": Range(0.01, 1000.0, "rad/s^2"), "acceleration_limit_b": Range(0.01, 1000.0, "rad/s^2"),
        "jerk_limit_a": Range(0.1, 1e5, "rad/s^3"), "jerk_limit_b": Range(0.1, 1e5, "rad/s^3"),
        "handle_damping": Range(1e-3, 100.0, "N s/m"), "handle_rotational_damping": Range(1e-5, 1.0, "N m s/rad"),
        "roll_symmetry": Range(1, 12, integer=True), "approach_distance": Range(0.0, 1.0, "m"),
        "approach_speed": Range(1e-3, 1.0, "m/s"),
    }

    def __post_init__(self) -> None:
        owner = "ControlParams"
        for name in ("feature_desired", "acceleration_limit_a", "acceleration_limit_b", "jerk_limit_a",
                     "jerk_limit_b"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or not values or (name == "feature_desired" and len(values) != 2):
                what = "two numbers (x, y)" if name == "feature_desired" else \
                    "a non-empty list of numbers (one per joint)"
                raise InvalidParameter(f"{owner}.{name} must be {what}, got {values!r}")
        check_ranges(self)
        if not isinstance(self.autonomy, str) or self.autonomy not in AUTONOMY_LEVEL_NAMES:
            raise InvalidParameter(f"{owner}.autonomy must be one of {', '.join(AUTONOMY_LEVEL_NAMES)}, "
                                   f"got {show(self.autonomy)}")
        # bounds that depend on another field
        require_range(owner, "hysteresis", self.hysteresis, 0.0, self.d_th)
        require_range(owner, "approach_distance", self.approach_distance, 0.0, self.d_th - self.hysteresis / 2)
        require_range(owner, "hold_distance", self.hold_distance, 1.0e-3, self.d_th - self.hysteresis / 2)


@dataclass(frozen=True)
class SystemParams:
    """All parameters of a dual-arm system: cost H, control gains, master device profile."""

    cost: CostParams = field(default_factory=CostParams)
    control: ControlParams = field(default_factory=ControlParams)
    device: str = "virtuose6d-desktop"  # a name of hsc.devices.profiles.DEVICE_PROFILES
    # [N] per translational axis: caps the cue below the device's own max_force (0: no extra cap);
    # an override may only lower the device's limit
    device_force_cap: float = 0.0

    # the static bound; the cap must also be at most the chosen device's max_force
    RANGES: ClassVar[Mapping[str, Range]] = {"device_force_cap": Range(0.0, 15.0, "N")}

    def __post_init__(self) -> None:
        if not isinstance(self.device, str):
            raise InvalidParameter(f"SystemParams.device must be a device name (a string), got {self.device!r}")
        profile = device_profile(self.device)  # raises InvalidParameter listing the valid names
        check_ranges(self)
        cap = self.device_force_cap
        if not (0.0 <= cap <= profile.max_force):
            raise InvalidParameter(f"SystemParams.device_force_cap must be in [0, {profile.max_force:g}] N "
                                   f"(0: the {profile.name} limit), got {cap!r}")

    def device_profile(self) -> DeviceProfile:
        """The master's profile with ``device_force_cap`` applied (the cue saturates there)."""
        profile = device_profile(self.device)
        return replace(profile, max_force=self.device_force_cap) if self.device_force_cap > 0 else profile

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_toml(self) -> str:
        return dict_to_toml(self.to_dict())

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml())

    @staticmethod
    def from_dict(data: dict[str, Any]) -> SystemParams:
        return build_dataclass(SystemParams, data, "params")

    @staticmethod
    def load(path: str | Path) -> SystemParams:
        data = read_toml(path, "parameter file", InvalidParameter)
        try:
            return SystemParams.from_dict(data)
        except InvalidParameter as exc:
            raise InvalidParameter(f"parameter file {path}: {exc}") from None

    def with_overrides(self, overrides: dict[str, Any]) -> SystemParams:
        """A copy with dotted-path overrides, e.g. ``{"cost.collision.rho": 0.01}``."""
        data = self.to_dict()
        for dotted, value in overrides.items():
            node = data
            parts = dotted.split(".")
            for part in parts[:-1]:
                if not isinstance(node.get(part), dict):
                    raise InvalidParameter(f"unknown parameter {dotted!r}")
                node = node[part]
            if parts[-1] not in node or isinstance(node[parts[-1]], dict):
                raise InvalidParameter(f"unknown parameter {dotted!r}")
            node[parts[-1]] = value
        return SystemParams.from_dict(data)


def parameter_ranges() -> Iterator[tuple[str, Range]]:
    """Every ranged parameter of :class:`SystemParams` as (dotted path, range), in file order."""
    def walk(obj: Any, prefix: str) -> Iterator[tuple[str, Range]]:
        ranges = getattr(obj, "RANGES", {})
        for f in fields(obj):
            value = getattr(obj, f.name)
            if hasattr(value, "__dataclass_fields__"):
                yield from walk(value, f"{prefix}{f.name}.")
            elif f.name in ranges:
                yield f"{prefix}{f.name}", ranges[f.name]
    yield from walk(SystemParams(), "")


def parameter_range(dotted: str) -> Range:
    """The range of one parameter by its dotted path, e.g. ``"cost.collision.rho"``."""
    for name, rng in parameter_ranges():
        if name == dotted:
            return rng
    raise InvalidParameter(f"no ranged parameter {dotted!r}")


def build_dataclass(cls: type[T], data: dict[str, Any], where: str) -> T:
    """Recursively build a (nested) parameter dataclass from a dict, refusing unknown keys."""
    if not isinstance(data, dict):
        raise InvalidParameter(f"{where} must be a table, got {type(data).__name__}")
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - set(known)
    if unknown:
        raise InvalidParameter(f"unknown parameter(s) in {where}: {', '.join(sorted(unknown))}; "
                               f"valid: {', '.join(known)}")
    default = cls()
    values = {}
    for name, value in data.items():
        current = getattr(default, name)
        if hasattr(current, "__dataclass_fields__"):
            values[name] = build_dataclass(type(current), value, f"{where}.{name}")
        elif isinstance(current, bool):
            if not isinstance(value, bool):
                raise InvalidParameter(f"{where}.{name} must be true or false, got {show(value)}")
            values[name] = value
        elif isinstance(current, int | float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InvalidParameter(f"{where}.{name} must be a number, got {show(value)}")
            values[name] = _as_float(value, f"{where}.{name}") if isinstance(current, float) else value
        elif isinstance(current, tuple):
            if not isinstance(value, list | tuple) or not all(isinstance(v, int | float) for v in value):
                raise InvalidParameter(f"{where}.{name} must be a list of numbers, got {show(value)}")
            values[name] = tuple(_as_float(v, f"{where}.{name}") for v in value)
        elif isinstance(current, str):
            if not isinstance(value, str):
                raise InvalidParameter(f"{where}.{name} must be a string, got {show(value)}")
            values[name] = value
        else:
            values[name] = value
    return replace(default, **values)  # type: ignore[type-var]


def _as_float(value: int | float, where: str) -> float:
    try:
        return float(value)
    except OverflowError:  # an integer beyond float range (e.g. 400 digits in a file)
        raise InvalidParameter(f"{where} is out of range: got {show(value)}") from None


def dict_to_toml(data: dict[str, Any], prefix: str = "") -> str:
    """TOML text of a nested dict of numbers/bools/strings (tables for nested dicts)."""
    scalars = [(k, v) for k, v in data.items() if not isinstance(v, dict)]
    tables = [(k, v) for k, v in data.items() if isinstance(v, dict)]
    lines = []
    if prefix and scalars:
        lines.append(f"[{prefix}]")
    for key, value in scalars:
        lines.append(f"{key} = {_toml_value(value)}")
    if scalars:
        lines.append("")
    for key, value in tables:
        lines.append(dict_to_toml(value, f"{prefix}.{key}" if prefix else key))
    return "\n".join(lines)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
