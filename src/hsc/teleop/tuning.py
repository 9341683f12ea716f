"""Live tuning of the gains and cost parameters (pure: validation, revert, TOML files).

Every change goes through the validated dataclasses (:meth:`hsc.params.SystemParams.with_overrides`,
:class:`hsc.devices.profiles.DeviceProfile`): an invalid value is refused with the validator's message and
the old value is kept (the page puts the slider back). Files are the parameter TOML of
:class:`~hsc.params.SystemParams`, the same that ``hsc trial --params FILE`` and ``hsc study --params
FILE`` read. The device force cap is ``SystemParams.device_force_cap`` (0: the device's own
limit; a cap may only lower it), so it is saved and loaded with the rest.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from hsc.devices.profiles import DeviceProfile
from hsc.errors import HscError, InvalidParameter
from hsc.params import Range, SystemParams, parameter_range

__all__ = ["FORCE_CAP_KEY", "TUNABLES", "Tunable", "Tuning", "TuningResult"]

FORCE_CAP_KEY = "device_force_cap"


@dataclass(frozen=True)
class Tunable:
    """One slider: a dotted SystemParams path (or :data:`FORCE_CAP_KEY`) and its slider step.

    The slider spans the parameter's valid range (:func:`hsc.params.parameter_range`, the one place
    of the ranges); a value a client sends from outside it, or one a bound between fields refuses
    (d_th below the hysteresis, a force cap above the device's), is refused and reverted.
    """

    key: str
    label: str
    step: float
    folder: str

    @property
    def range(self) -> Range:
        return parameter_range(self.key)

    @property
    def low(self) -> float:
        return float(self.range.lo)

    @property
    def high(self) -> float:
        return float(self.range.hi)

    @property
    def unit(self) -> str:
        return self.range.unit


def _barrier(term: str, title: str, rho_step: float) -> tuple[Tunable, ...]:
    return (
        Tunable(f"cost.{term}.rho", f"{title} rho", rho_step, f"H: {title}"),
        Tunable(f"cost.{term}.alpha", f"{title} alpha", 0.5, f"H: {title}"),
        Tunable(f"cost.{term}.beta", f"{title} beta", 0.05, f"H: {title}"),
    )


TUNABLES: tuple[Tunable, ...] = (
    Tunable("control.k_A", "k_A (eq 8)", 0.01, "gains"),
    Tunable("control.k_A1", "k_A1 (eqs 11, 13)", 0.01, "gains"),
    Tunable("control.k_A2", "k_A2 (eqs 11, 13)", 0.01, "gains"),
    Tunable("control.k_B1", "k_B1 (eq 7)", 0.01, "gains"),
    Tunable("control.k_B2", "k_B2 (eq 7)", 0.01, "gains"),
    Tunable("control.k_M", "k_M (eqs 15-17)", 0.01, "gains"),
    Tunable("control.d_th", "d_th", 0.01, "gains"),
    Tunable(FORCE_CAP_KEY, "force cap", 0.5, "gains"),
    *_barrier("joint_limits", "joint limits", 1e-3),
    *_barrier("singularity", "singularity", 1e-5),
    *_barrier("collision", "collision", 1e-4),
    *_barrier("environment", "environment", 1e-4),
)
_BY_KEY = {t.key: t for t in TUNABLES}


class TuningResult(NamedTuple):
    """Outcome of :meth:`Tuning.apply`: ``value`` is the one now in force (the old one if refused)."""

    ok: bool
    key: str
    value: float
    message: str


def _get(params: SystemParams, dotted: str) -> object:
    node: object = params
    for part in dotted.split("."):
        node = getattr(node, part)
    return node


class Tuning:
    """The parameters in force: SystemParams and the master's DeviceProfile (with its force cap).

    Not thread-safe by itself; :class:`hsc.teleop.session.TeleopSession` serialises the calls.
    """

    def __init__(self, params: SystemParams, profile: DeviceProfile | None = None) -> None:
        if not isinstance(params, SystemParams):
            raise InvalidParameter(f"params must be a SystemParams, got {type(params).__name__}")
        self.params = params
        self.profile = profile if profile is not None else params.device_profile()
        self.version = 0  # incremented at every accepted change

    def value(self, key: str) -> float:
        """Current value of a tunable key (the force cap: the limit in force, [N])."""
        if key == FORCE_CAP_KEY:
            return float(self.profile.max_force)
        return float(_get(self.params, self._known(key)))  # type: ignore[arg-type]

    def values(self) -> dict[str, float]:
        return {t.key: self.value(t.key) for t in TUNABLES}

    @staticmethod
    def _known(key: str) -> str:
        if key not in _BY_KEY:
            raise InvalidParameter(f"unknown tunable {key!r}; valid: {', '.join(_BY_KEY)}")
        return key

    def apply(self, key: str, value: object) -> TuningResult:
        """Validate and apply one change; on failure nothing changes and the message says why."""
        try:
            self._known(key)
        except InvalidParameter as exc:
            return TuningResult(False, key, math.nan, str(exc))
        old = self.value(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return TuningResult(False, key, old, f"refused {key} = {value!r}: not a finite number; kept {old:g}")
        value = float(value)
        if key == FORCE_CAP_KEY and value <= 0.0:  # in the file 0 means "the device's own limit"
            return TuningResult(False, key, old, f"refused {key} = {value:g}: the cap must be > 0 and at most "
                                                 f"the device's max_force; kept {old:g}")
        try:
            params = self.params.with_overrides({key: value})
            profile = params.device_profile() if key == FORCE_CAP_KEY else self.profile
        except HscError as exc:
            return TuningResult(False, key, old, f"refused {key} = {value:g}: {exc}; kept {old:g}")
        self.params, self.profile = params, profile
        self.version += 1
        return TuningResult(True, key, value, f"{key} = {value:g}")

    def to_toml(self) -> str:
        """The parameter file text (SystemParams TOML, force cap included)."""
        header = "# hsc parameter file written by `hsc teleop`; read by hsc trial/study --params.\n\n"
        return header + self.params.to_toml()

    def checked_toml(self) -> str:
        """:meth:`to_toml`, checked to load back (a file that would not load is never written)."""
        text = self.to_toml()
        SystemParams.from_dict(_parse(text))
        return text

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_toml` to ``path`` atomically (temporary file + rename); returns the path.

        A library call: it writes where it is told. The teleop page writes through
        :class:`hsc.teleop.param_files.ParamFolder`, which never replaces a file it did not write.
        """
        path = Path(path)
        text = self.checked_toml()
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def set_autonomy(self, level: str) -> bool:
        """Arm A's autonomy level (``control.autonomy``, a name of hsc.params.AUTONOMY_LEVEL_NAMES, already
        checked by the caller); whether it changed."""
        if level == self.params.control.autonomy:
            return False
        self.params = self.params.with_overrides({"control.autonomy": level})
        self.version += 1
        return True

    def load(self, path: str | Path) -> SystemParams:
        """Replace the parameters by a file's (validated; on error nothing changes and
        InvalidParameter is raised), force cap included."""
        params = SystemParams.load(path)
        self.params, self.profile = params, params.device_profile()
        self.version += 1
        return params


def _parse(text: str) -> dict[str, object]:
    import tomllib

    return tomllib.loads(text)
