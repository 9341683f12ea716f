"""Force Dimension haptic devices (omega.x, sigma.x, lambda.x, delta.x, Novint Falcon) as a
:class:`~hsc.devices.base.HapticDevice`, through the ``forcedimension-core`` Python bindings of the
vendor's DHD library (extra ``haptic-shared-control[forcedimension]``; the bindings load the vendor's ``libdrd``
shared library when they are imported, so the Force Dimension SDK must be installed as well).

**Not tried on a device.** No Force Dimension device was available while this backend was
written. Its mapping (frames, units, signs, saturation, buttons, the gravity-compensation call,
the error messages, a lost device) is tested against a stand-in of the bindings' functions
(``tests/standin_forcedimension.py``) whose names and signatures a test compares with the real
bindings' source. What a device would add (the real sign of each axis, the wrist's rest frame,
servo timing under load) is listed in docs/devices.md.

Frames and units
----------------
Force Dimension's device frame D (the vendors' user manuals): origin at the centre of the
translational workspace, **x toward the operator, y to the operator's right, z up** (right-handed).
The bindings return SI units: position [m], linear velocity [m/s], the wrist's rotation matrix
R_D_wrist (identity with every wrist joint at zero), angular velocity [rad/s] in D; they take force
[N] and torque [N m] in D.

hsc's master frame M for a desk device (docs/devices.md), shared with the SpaceMouse backend:
**x away from the operator, y to the operator's left, z up**. So by default
``R_M_device = Rz(pi) = diag(-1, -1, 1)``; any proper rotation can be given instead. Then

- position ``p_M = R_M_device p_D`` [m], velocities ``v_M = R v_D`` [m/s], ``w_M = R w_D`` [rad/s];
- rotation ``R_M_handle = R (R_D_wrist R_wrist_zero^T) R^T``: the wrist's rotation away from its
  rest orientation ``R_wrist_zero`` (identity by default; the bindings note that an omega.6 reports
  its wrist in a frame turned by pi/4 about y), with its axis expressed in M;
- wrench: ``f_M`` is saturated per axis of M at the profile (``hsc.devices.saturation.saturate_wrench``: an
  omega.6 profile renders no torque, a sigma.7 one renders +-0.2 N m), then
  ``f_D = R^T f_M``, ``tau_D = R^T tau_M`` are sent with ``dhd.setForceAndTorque``.

The device's own servo
----------------------
A haptic device must have its force refreshed at about 1 kHz, while hsc's control loop runs at
100 Hz. So, by default (``servo=True``), :meth:`open` starts a background thread at the profile's
rate (1 kHz) that, every period, reads the state (pose, velocities, buttons), stamps it with
``time.monotonic()`` at the read, and sends the *held* wrench: the last one :meth:`write_wrench`
gave, saturated and in D. :meth:`read` returns the newest sample without touching the device, so
``sample_age`` is the age of the last servo read (a stalled servo shows as a growing age, which
the loop's timeout catches). Button presses are seen at the servo rate, so a short press toggles
the gripper even between two control ticks. If no wrench arrives for ``wrench_timeout`` (the
control loop died or stalled), the servo renders zero force. Python's thread timing is best
effort: the period is kept with a deadline (no drift) and late periods are counted (``overruns``);
what the device does between two late refreshes is up to its controller (not measured). With ``servo=False`` every
:meth:`read` polls the device and every :meth:`write_wrench` sends at once (for tools and tests
that drive the device from their own 1 kHz loop).

A failed read or write after :meth:`open` (the device unplugged or switched off) raises
:class:`hsc.errors.DeviceLost`; the servo then stops and tries to send zero force.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import io
import math
import threading
import time
import types
from collections.abc import Callable
from typing import Any

import numpy as np

from hsc.devices.backends import DeviceContext
from hsc.devices.base import DeviceSample
from hsc.devices.profiles import DEVICE_PROFILES, DeviceProfile, device_profile
from hsc.devices.saturation import saturate_wrench
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration, InvalidParameter
from hsc.validation import finite_vector, positive_number

__all__ = ["DEFAULT_R_M_DEVICE", "ForceDimensionDevice", "profile_for_device_type"]

# M: x away from the operator, y left, z up; D: x toward the operator, y right, z up.
DEFAULT_R_M_DEVICE = np.diag([-1.0, -1.0, 1.0])

# forcedimension_core.constants.DeviceType values -> hsc profile names (CHAI3D's limits). The
# omega.7 has the omega.6's passive wrist (no torque) and translational limits.
_PROFILE_OF_TYPE = {
    34: "omega.6", 36: "omega.6",  # OMEGA6_RIGHT, OMEGA6_LEFT
    35: "omega.6", 37: "omega.6",  # OMEGA7_RIGHT, OMEGA7_LEFT
    104: "sigma.7", 105: "sigma.7",  # SIGMA7_RIGHT, SIGMA7_LEFT
    108: "lambda.7", 109: "lambda.7",  # LAMBDA7_RIGHT, LAMBDA7_LEFT
}
_ERROR_TIMEOUT = 7  # forcedimension_core.constants.ErrorNum.TIMEOUT (velocity estimator not ready)
_INSTALL_BINDINGS = "pip install 'haptic-shared-control[forcedimension]'"
_INSTALL_SDK = ("install the Force Dimension SDK (3.16 or later) and set FDSDK to its folder "
                "so that the bindings find libdrd")


def profile_for_device_type(device_type: int, name: str = "") -> DeviceProfile:
    """The hsc profile of a DHD device type (``dhd.getSystemType``), or DeviceUnavailable when hsc
    has none (Falcon, delta.3, omega.3, ...: pass ``profile=DeviceProfile(...)`` with its limits)."""
    key = _PROFILE_OF_TYPE.get(int(device_type))
    if key is None:
        raise DeviceUnavailable(f"hsc has no built-in profile for the Force Dimension device {name or device_type!r} "
                                f"(type {int(device_type)}); pass profile=DeviceProfile(...) with its force limits")
    return DEVICE_PROFILES[key]


def _rotation(value: object, what: str) -> np.ndarray:
    R = np.array(value, dtype=float)
    if (R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
            or np.linalg.det(R) < 0):
        raise InvalidConfiguration(f"{what} must be a proper 3x3 rotation matrix")
    return R


def _button_index(value: int | None, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 32:
        raise InvalidParameter(f"ForceDimensionDevice.{what} must be None or a button index 0..31, got {value!r}")
    return value


def _load_bindings() -> types.ModuleType:
    """``forcedimension_core.dhd``, or DeviceUnavailable with one line naming what to install."""
    try:
        found = importlib.util.find_spec("forcedimension_core") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise DeviceUnavailable(f"the Force Dimension bindings are not installed: {_INSTALL_BINDINGS}")
    try:
        # the bindings print their own diagnosis when libdrd is missing: the one line below replaces it
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            return importlib.import_module("forcedimension_core.dhd")
    except (ImportError, OSError) as exc:  # the bindings load libdrd at import
        raise DeviceUnavailable(f"the Force Dimension vendor library libdrd could not be loaded; "
                                f"{_INSTALL_SDK}") from exc


class ForceDimensionDevice:
    """``ForceDimensionDevice(profile="omega.6", gripper_button=0, clutch_button=None, ...)``.

    Args:
        profile: a :class:`DeviceProfile`, a name of ``hsc.devices.profiles.DEVICE_PROFILES``, or ``"auto"``
            (chosen at :meth:`open` from the device type; until then the omega.6 profile, which
            renders no torque). A profile with torque on a device without an active wrist is refused.
        device_index: which connected device to open (``dhd.openID``); None opens the first.
        R_M_device: (3, 3) rotation mapping device axes D to hsc's master axes M (default Rz(pi)).
        R_wrist_zero: (3, 3) the wrist frame the device reports at the handle's rest orientation.
        gripper_button, clutch_button: DHD button indices (0 is the handle's main button) or None.
        gripper_toggle: a press of the gripper button toggles "close the gripper" (default); False:
            the gripper is closed while the button is held.
        gravity_compensation: ask the device to compensate the handle's weight (default True).
        servo: run the device servo thread (see the module docstring).
        wrench_timeout: [s] the servo renders zero force when no wrench arrived for this long.
        clock: the loop clock (``time.monotonic``) used to stamp samples.
    """

    renders_force = True

    def __init__(self, profile: DeviceProfile | str = "omega.6", *, device_index: int | None = None,
                 R_M_device: np.ndarray | None = None, R_wrist_zero: np.ndarray | None = None,
                 gripper_button: int | None = 0, clutch_button: int | None = None, gripper_toggle: bool = True,
                 gravity_compensation: bool = True, servo: bool = True, wrench_timeout: float = 0.1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._auto_profile = isinstance(profile, str) and profile.strip().lower() == "auto"
        if self._auto_profile:
            self.profile: DeviceProfile = DEVICE_PROFILES["omega.6"]
        elif isinstance(profile, DeviceProfile):
            self.profile = profile
        else:
            self.profile = device_profile(profile)
        if device_index is not None and (isinstance(device_index, bool) or not isinstance(device_index, int)
                                         or device_index < 0):
            raise InvalidParameter(f"ForceDimensionDevice.device_index must be None or an int >= 0, "
                                   f"got {device_index!r}")
        self.device_index = device_index
        self.R_M_device = _rotation(DEFAULT_R_M_DEVICE if R_M_device is None else R_M_device, "R_M_device")
        self.R_wrist_zero = _rotation(np.eye(3) if R_wrist_zero is None else R_wrist_zero, "R_wrist_zero")
        self.gripper_button = _button_index(gripper_button, "gripper_button")
        self.clutch_button = _button_index(clutch_button, "clutch_button")
        if self.gripper_button is not None and self.gripper_button == self.clutch_button:
            raise InvalidParameter("ForceDimensionDevice: gripper_button and clutch_button must differ")
        self.gripper_toggle = bool(gripper_toggle)
        self.gravity_compensation = bool(gravity_compensation)
        self.servo = bool(servo)
        self.wrench_timeout = positive_number(wrench_timeout, "ForceDimensionDevice.wrench_timeout", unit="s")
        self._clock = clock
        self.name = ""  # dhd.getSystemName once open
        self.overruns = 0  # servo periods that ended after their deadline
        self._dhd: Any = None
        self._id = -1
        self._has_wrist = False
        self._lock = threading.Lock()
        self._sample: DeviceSample | None = None
        self._failure: str | None = None
        self._held = (np.zeros(3), np.zeros(3))  # force [N], torque [N m] in D
        self._held_stamp = -math.inf
        self._locks = np.zeros(6, dtype=bool)
        self._gripper_closed = False
        self._gripper_before = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ open / close
    def open(self) -> None:
        """Load the bindings, open the device, enable gravity compensation and forces, start the servo.

        Raises:
            DeviceUnavailable: bindings or vendor library missing, no device, or it does not open.
            InvalidConfiguration: the profile renders torque but the device has no active wrist.
        """
        if self._dhd is not None:
            return
        dhd = _load_bindings()
        count = dhd.getDeviceCount()
        if count < 1:
            raise DeviceUnavailable("no Force Dimension device found: plug it in, switch it on and check the "
                                    "USB permissions (the vendor's udev rules)")
        device_id = dhd.open() if self.device_index is None else dhd.openID(self.device_index)
        if device_id < 0:
            raise DeviceUnavailable(f"the Force Dimension device did not open ({dhd.errorGetLastStr()}); "
                                    "is another program using it?")
        try:
            self._configure(dhd, device_id)
        except BaseException:
            dhd.close(device_id)
            raise
        self._dhd, self._id = dhd, device_id
        self._failure = None
        self._sample = None
        self._held, self._held_stamp = (np.zeros(3), np.zeros(3)), -math.inf
        try:  # the first sample exists once open() returns
            if self.servo:
                self._servo_tick()
            else:
                self._sample = self._read_device()
        except DeviceLost as exc:
            self.close()
            raise DeviceUnavailable(f"the Force Dimension device opened but could not be read ({exc})") from exc
        if self.servo:
            self._stop.clear()
            self._thread = threading.Thread(target=self._servo_run, name="hsc-forcedimension-servo", daemon=True)
            self._thread.start()

    def _configure(self, dhd: Any, device_id: int) -> None:
        device_type = int(dhd.getSystemType(device_id))
        self.name = dhd.getSystemName(device_id) or ""
        if self._auto_profile:
            self.profile = profile_for_device_type(device_type, self.name)
        self._has_wrist = bool(dhd.hasWrist(device_id))
        if self.profile.renders_torque and not dhd.hasActiveWrist(device_id):
            raise InvalidConfiguration(f"profile {self.profile.name} renders torque but the {self.name or 'device'} "
                                       "has no active wrist; use a profile with max_torque=0 (e.g. omega.6)")
        if dhd.setGravityCompensation(self.gravity_compensation, device_id) < 0:
            raise DeviceUnavailable(f"gravity compensation could not be set on the {self.name or 'device'} "
                                    f"({dhd.errorGetLastStr()})")
        if dhd.enableForce(True, device_id) < 0:
            raise DeviceUnavailable(f"forces could not be enabled on the {self.name or 'device'} "
                                    f"({dhd.errorGetLastStr()})")
        if dhd.setForceAndTorque([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], device_id) < 0:
            raise DeviceUnavailable(f"the {self.name or 'device'} refused a zero force ({dhd.errorGetLastStr()})")

    def close(self) -> None:
        """Stop the servo, send zero force, disable forces and close the device (best effort)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        dhd, device_id = self._dhd, self._id
        self._dhd, self._id = None, -1
        if dhd is None:
            return
        for call in (lambda: dhd.setForceAndTorque([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], device_id),
                     lambda: dhd.enableForce(False, device_id), lambda: dhd.close(device_id)):
            with contextlib.suppress(Exception):  # the device may already be gone; keep closing
                call()

    def __enter__(self) -> ForceDimensionDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ HapticDevice
    def read(self) -> DeviceSample:
        """The newest sample in M (servo: the last servo read; otherwise: a read now).

        Raises:
            DeviceError: the device is not open.
            DeviceLost: a read or write failed since open.
        """
        self._require_open()
        if not self.servo:
            self._sample = self._read_device()
        with self._lock:
            failure, sample = self._failure, self._sample
        if failure is not None:
            raise DeviceLost(failure)
        assert sample is not None  # open() took the first sample
        return sample

    def write_wrench(self, wrench: np.ndarray) -> None:
        """Hold the wrench ``[f (N), tau (N m)]`` (6,) in M: saturated per axis at the profile, then
        turned into D. The servo sends it every period; without the servo it is sent now.

        Raises:
            InvalidConfiguration: not 6 finite numbers (nothing reaches the device).
            DeviceError: the device is not open. DeviceLost: it stopped answering.
        """
        wrench_M = saturate_wrench(finite_vector(wrench, 6, "master wrench"), self.profile)
        self._require_open()
        R_T = self.R_M_device.T
        held = (R_T @ wrench_M[:3], R_T @ wrench_M[3:])
        with self._lock:
            failure = self._failure
            self._held, self._held_stamp = held, float(self._clock())
        if failure is not None:
            raise DeviceLost(failure)
        if not self.servo:
            self._send(*held)

    def set_axis_locks(self, mask: np.ndarray) -> None:
        """Accepted and stored, not rendered: this backend renders no lock springs (the controller's
        selection of the locked components still applies)."""
        locks = np.array(mask, dtype=bool)
        if locks.shape != (6,):
            raise InvalidConfiguration(f"axis lock mask must be 6 booleans (vx vy vz wx wy wz), got shape "
                                       f"{locks.shape}")
        self._locks = locks

    def sample_age(self, now: float) -> float:
        sample = self._sample
        return math.inf if sample is None else now - sample.stamp

    @property
    def held_wrench_device(self) -> np.ndarray:
        """The wrench the servo sends, (6,) [N, N m] in the device frame D."""
        with self._lock:
            force, torque = self._held
        return np.concatenate([force, torque])

    # ------------------------------------------------------------------ device access
    def _require_open(self) -> None:
        if self._dhd is None:
            raise DeviceError("the Force Dimension device is not open; call open() first")

    def _lost(self, what: str) -> DeviceLost:
        try:
            detail = self._dhd.errorGetLastStr()
        except Exception:
            detail = "no error text"
        name = f" {self.name}" if self.name else ""
        return DeviceLost(f"the Force Dimension device{name} stopped answering: {what} failed ({detail})")

    def _read_device(self) -> DeviceSample:
        dhd, device_id = self._dhd, self._id
        p_D = [0.0, 0.0, 0.0]
        R_D = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        if self._has_wrist:
            status = dhd.getPositionAndOrientationFrame(p_D, R_D, device_id)
        else:
            status = dhd.getPosition(p_D, device_id)
        if status < 0:
            raise self._lost("reading the position")
        stamp = float(self._clock())
        v_D = self._velocity(dhd.getLinearVelocity, "linear")
        w_D = self._velocity(dhd.getAngularVelocityRad, "angular") if self._has_wrist else [0.0, 0.0, 0.0]
        mask = int(dhd.getButtonMask(device_id))
        R = self.R_M_device
        p_M = R @ np.array(p_D, dtype=float)
        R_M_handle = R @ (np.array(R_D, dtype=float) @ self.R_wrist_zero.T) @ R.T
        twist = np.concatenate([R @ np.array(v_D, dtype=float), R @ np.array(w_D, dtype=float)])
        if not (np.all(np.isfinite(p_M)) and np.all(np.isfinite(R_M_handle)) and np.all(np.isfinite(twist))):
            raise self._lost("a finite reading")
        return DeviceSample(stamp, twist, p_M, R_M_handle, clutch=self._pressed(mask, self.clutch_button),
                            gripper=self._gripper(self._pressed(mask, self.gripper_button)))

    def _velocity(self, get: Callable[..., int], what: str) -> list[float]:
        """One velocity read; zero while the SDK's estimator has too few positions (its TIMEOUT)."""
        out = [0.0, 0.0, 0.0]
        if get(out, self._id) < 0:
            if int(self._dhd.errorGetLast()) != _ERROR_TIMEOUT:
                raise self._lost(f"reading the {what} velocity")
            out = [0.0, 0.0, 0.0]
        return out

    @staticmethod
    def _pressed(mask: int, index: int | None) -> bool:
        return index is not None and bool((mask >> index) & 1)

    def _gripper(self, pressed: bool) -> bool:
        if not self.gripper_toggle:
            return pressed
        if pressed and not self._gripper_before:
            self._gripper_closed = not self._gripper_closed
        self._gripper_before = pressed
        return self._gripper_closed

    def _send(self, force_D: np.ndarray, torque_D: np.ndarray) -> None:
        if self._dhd.setForceAndTorque([float(v) for v in force_D], [float(v) for v in torque_D], self._id) < 0:
            raise self._lost("sending the force")

    # ------------------------------------------------------------------ servo thread
    def _servo_tick(self) -> None:
        sample = self._read_device()
        with self._lock:
            self._sample = sample
            fresh = sample.stamp - self._held_stamp <= self.wrench_timeout
            force, torque = self._held if fresh else (np.zeros(3), np.zeros(3))
        self._send(force, torque)

    def _servo_run(self) -> None:
        period = self.profile.dt
        deadline = time.monotonic()
        while not self._stop.is_set():
            try:
                self._servo_tick()
            except Exception as exc:  # a lost device (or anything else): stop rendering, report at read()
                message = str(exc) if isinstance(exc, DeviceLost) else (
                    f"the Force Dimension servo failed: {type(exc).__name__}: {exc}")
                with self._lock:
                    self._failure = message
                with contextlib.suppress(Exception):  # the device may be gone; nothing more to do
                    self._dhd.setForceAndTorque([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], self._id)
                return
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                self.overruns += 1
                deadline = time.monotonic()  # no catch-up burst after a stall


def from_run(context: DeviceContext) -> ForceDimensionDevice:
    """``hsc run --device forcedimension``: the first device, with the omega.6 profile (the device's own
    limits, not the parameters' profile)."""
    return ForceDimensionDevice()
