"""Force Dimension haptic devices (omega.x, sigma.x, lambda.x) as a
:class:`~hsc.devices.base.HapticDevice`, served by a native thread that calls the vendor's SDK
library (libdrd) directly (:mod:`hsc.devices.servo`; the Force Dimension SDK must be installed, a
C compiler builds the servo at first use).

**Not tried on a device.** No Force Dimension device was available while this backend was
written. Its mapping (frames, units, signs, caps, buttons, the SDK calls, the error messages, a lost
device, the watchdog, the status and calibration checks) is tested against a stand-in of the SDK
library (``tests/native/standin_libdrd.c``, a C library built by the tests, which the real
``forcedimension-core`` bindings also load). What only a device can show is listed in docs/devices.md.

Frames and units
----------------
Force Dimension's device frame D (the vendors' user manuals): origin at the centre of the
translational workspace, **x toward the operator, y to the operator's right, z up** (right-handed).
The SDK reads SI units: position [m], linear velocity [m/s], the wrist's rotation matrix
R_D_wrist, angular velocity [rad/s] in D; it takes force [N] and torque [N m] in D.

hsc's master frame M for a desk device (docs/devices.md), shared with the SpaceMouse backend:
**x away from the operator, y to the operator's left, z up**. So by default
``R_M_device = Rz(pi) = diag(-1, -1, 1)``; any proper rotation can be given instead. Then

- position ``p_M = R_M_device p_D`` [m], velocities ``v_M = R v_D`` [m/s], ``w_M = R w_D`` [rad/s];
- rotation ``R_M_handle = R (R_D_wrist R_wrist_zero^T) R^T``: the wrist's rotation away from its
  rest orientation ``R_wrist_zero`` (by default the profile's ``wrist_rest``: pi/4 about the
  device's y for an omega.6, whose SDK reports its wrist in a frame turned so), with its axis in M;
- wrench: ``f_M`` is clamped at the device's rating (``hsc.devices.saturation.rated_wrench``: per
  axis, then the force's norm at ``max_force`` and the torque's at ``max_torque``; an omega.6
  renders no torque), then ``f_D = R^T f_M``, ``tau_D = R^T tau_M`` are held for the servo.

The device's own servo and safety
---------------------------------
:meth:`open` loads the SDK library, opens the device and starts the servo thread, which runs in C
at the profile's rate (1 kHz) outside Python's interpreter lock. Every period it reads the pose,
velocities, buttons and status, stamps the reading with CLOCK_MONOTONIC (``time.monotonic()``), and
sends the held wrench (zero when none arrived for ``wrench_timeout``, or when it is not finite),
capped again at the rated force and torque. :meth:`read` returns the newest servo sample;
``sample_age`` is its age (a stopped servo shows as a growing age, which the loop's timeout
catches). A press of the gripper button is counted by the servo, so a short press toggles the
gripper even between two control ticks.

At open, before forces are enabled: the device must be calibrated (``drdIsInitialized``), or
:meth:`open` refuses with one line saying what to do (``auto_init=True`` lets hsc run the SDK's
``drdAutoInit``, which moves the handle by itself); gravity compensation is set; the SDK caps the
force and torque at the profile's rating (``dhdSetMaxForce``/``dhdSetMaxTorque``, a second cap
inside the SDK); the firmware watchdog is set (``dhdSetWatchdog``, ``watchdog`` seconds in steps
of 125 us, at most 31.875 ms), so the device itself disables its forces when the host stops
sending. Every tick the servo reads the device's status: whether forces are on and the brake
engaged (the velocity threshold, the force button, the watchdog); :attr:`status` holds it and
every change is reported as one line (``on_status``, standard error by default).

A failed read or write after :meth:`open` (the device unplugged or switched off) stops the servo,
which tries to send zero force; the next :meth:`read` raises :class:`hsc.errors.DeviceLost`.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from hsc.devices.backends import DeviceContext, keyword_options
from hsc.devices.base import DeviceSample
from hsc.devices.profiles import DEVICE_PROFILES, DeviceProfile, device_profile
from hsc.devices.saturation import rated_wrench
from hsc.devices.servo import NativeServo, ServoConfig, ServoSample, find_sdk_library
from hsc.errors import DeviceError, DeviceUnavailable, InvalidConfiguration, InvalidParameter
from hsc.geometry import so3_exp
from hsc.validation import finite_vector, positive_number

__all__ = ["DEFAULT_R_M_DEVICE", "DeviceStatus", "ForceDimensionDevice", "from_run", "profile_for_device_type"]

# M: x away from the operator, y left, z up; D: x toward the operator, y right, z up.
DEFAULT_R_M_DEVICE = np.diag([-1.0, -1.0, 1.0])

# DHD device types (forcedimension_core.constants.DeviceType) -> hsc profile names (CHAI3D's
# limits). The omega.7 has the omega.6's passive wrist (no torque) and translational limits.
_PROFILE_OF_TYPE = {
    34: "omega.6", 36: "omega.6",  # OMEGA6_RIGHT, OMEGA6_LEFT
    35: "omega.6", 37: "omega.6",  # OMEGA7_RIGHT, OMEGA7_LEFT
    104: "sigma.7", 105: "sigma.7",  # SIGMA7_RIGHT, SIGMA7_LEFT
    108: "lambda.7", 109: "lambda.7",  # LAMBDA7_RIGHT, LAMBDA7_LEFT
}
# the device's last force-off cause (dhdGetStatus, DHD_FORCEOFF_*)
FORCE_OFF_CAUSES = {0: "none", 1: "the force button", 2: "the velocity threshold", 3: "the firmware watchdog",
                    4: "software", 5: "a USB disconnection", 6: "the dead-man switch"}
WATCHDOG_STEP = 125e-6  # [s] dhdSetWatchdog's unit
WATCHDOG_MAX = 255 * WATCHDOG_STEP  # [s] its largest value (an unsigned char)


class DeviceStatus(NamedTuple):
    """What the device's status says of its forces, read every servo tick (dhdGetStatus)."""

    forces_on: bool
    brake_on: bool
    force_off_cause: int  # DHD_FORCEOFF_*: 0 none, 1 button, 2 velocity, 3 watchdog, ...

    @property
    def rendering(self) -> bool:
        return self.forces_on and not self.brake_on

    def line(self, name: str) -> str:
        """The one line reporting this status."""
        if self.rendering:
            return f"the Force Dimension {name}'s forces are on"
        cause = FORCE_OFF_CAUSES.get(self.force_off_cause, f"code {self.force_off_cause}")
        state = "brake engaged" if self.brake_on else "forces off"
        return (f"the Force Dimension {name}'s cue is not rendered ({state}, cause: {cause}); press the device's "
                "force button to turn forces on again")


def _stderr(line: str) -> None:
    print(f"hsc: {line}", file=sys.stderr, flush=True)


def profile_for_device_type(device_type: int, name: str = "") -> DeviceProfile:
    """The hsc profile of a DHD device type (``dhd.getSystemType``), or DeviceUnavailable when hsc
    has none (Falcon, delta.3, omega.3, ...: pass ``profile=DeviceProfile(...)`` with its limits)."""
    key = _PROFILE_OF_TYPE.get(int(device_type))
    if key is None:
        raise DeviceUnavailable(f"hsc has no built-in profile for the Force Dimension device {name or device_type!r} "
                                f"(type {int(device_type)}); pass profile=DeviceProfile(...) with its force limits")
    return DEVICE_PROFILES[key]


def _rotation(value: object, what: str) -> np.ndarray:
    try:
        R = np.array(value, dtype=float)
    except (TypeError, ValueError):
        R = np.zeros(0)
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




class ForceDimensionDevice:
    """``ForceDimensionDevice(profile="omega.6", gripper_button=0, clutch_button=None, ...)``.

    Args:
        profile: a :class:`DeviceProfile`, a name of ``hsc.devices.profiles.DEVICE_PROFILES``, or ``"auto"``
            (chosen at :meth:`open` from the device type; until then the omega.6 profile, which
            renders no torque). A profile with torque on a device without an active wrist is refused.
        device_index: which connected device to open (``drdOpenID``); None opens the first.
        R_M_device: (3, 3) rotation mapping device axes D to hsc's master axes M (default Rz(pi)).
        R_wrist_zero: (3, 3) the wrist frame the device reports at the handle's rest orientation
            (default: the profile's ``wrist_rest``).
        gripper_button, clutch_button: DHD button indices (0 is the handle's main button) or None.
        gripper_toggle: a press of the gripper button toggles "close the gripper" (default); False:
            the gripper is closed while the button is held.
        gravity_compensation: ask the device to compensate the handle's weight (default True).
        wrench_timeout: [s] the servo renders zero force when no wrench arrived for this long.
        watchdog: [s] the firmware watchdog (0 < watchdog <= 31.875 ms, rounded to 125 us), or 0 for
            none (a host that stops then leaves the last force on).
        auto_init: calibrate an uncalibrated device with ``drdAutoInit`` (it moves the handle by
            itself); False (default): refuse to open it.
        realtime: ask for real-time scheduling of the servo thread (kept normal when refused;
            :attr:`realtime` says which).
        sdk_library: the SDK library file (default: found as the vendor installs it,
            :func:`hsc.devices.servo.find_sdk_library`).
        on_status: called with one line at every change of the device's force status (default:
            printed to standard error).
    """

    renders_force = True

    def __init__(self, profile: DeviceProfile | str = "omega.6", *, device_index: int | None = None,
                 R_M_device: object = None, R_wrist_zero: object = None,
                 gripper_button: int | None = 0, clutch_button: int | None = None, gripper_toggle: bool = True,
                 gravity_compensation: bool = True, wrench_timeout: float = 0.1, watchdog: float = 0.02,
                 auto_init: bool = False, realtime: bool = True, sdk_library: str | None = None,
                 on_status: Callable[[str], None] | None = None) -> None:
        owner = "ForceDimensionDevice"
        self._auto_profile = isinstance(profile, str) and profile.strip().lower() == "auto"
        if self._auto_profile:
            self.profile: DeviceProfile = DEVICE_PROFILES["omega.6"]
        elif isinstance(profile, DeviceProfile):
            self.profile = profile
        else:
            self.profile = device_profile(profile)
        if device_index is not None and (isinstance(device_index, bool) or not isinstance(device_index, int)
                                         or not 0 <= device_index < 128):
            raise InvalidParameter(f"{owner}.device_index must be None or an int 0..127, got {device_index!r}")
        self.device_index = device_index
        self.R_M_device = _rotation(DEFAULT_R_M_DEVICE if R_M_device is None else R_M_device, "R_M_device")
        self._R_wrist_zero_given = None if R_wrist_zero is None else _rotation(R_wrist_zero, "R_wrist_zero")
        self.gripper_button = _button_index(gripper_button, "gripper_button")
        self.clutch_button = _button_index(clutch_button, "clutch_button")
        if self.gripper_button is not None and self.gripper_button == self.clutch_button:
            raise InvalidParameter(f"{owner}: gripper_button and clutch_button must differ")
        for name, flag in (("gripper_toggle", gripper_toggle), ("gravity_compensation", gravity_compensation),
                           ("auto_init", auto_init), ("realtime", realtime)):
            if not isinstance(flag, bool):
                raise InvalidParameter(f"{owner}.{name} must be true or false, got {flag!r}")
        self.gripper_toggle, self.gravity_compensation = gripper_toggle, gravity_compensation
        self.auto_init, self.want_realtime = auto_init, realtime
        self.wrench_timeout = positive_number(wrench_timeout, f"{owner}.wrench_timeout", unit="s")
        if isinstance(watchdog, bool) or not isinstance(watchdog, int | float) or not math.isfinite(watchdog) \
                or not 0.0 <= watchdog <= WATCHDOG_MAX + 1e-12 or 0.0 < watchdog < WATCHDOG_STEP:
            raise InvalidParameter(f"{owner}.watchdog must be 0 (none) or {WATCHDOG_STEP * 1e6:.0f} us to "
                                   f"{WATCHDOG_MAX * 1e3:.3f} ms [s], got {watchdog!r}")
        self.watchdog = float(watchdog)
        if sdk_library is not None and not (isinstance(sdk_library, str) and sdk_library.strip()):
            raise InvalidParameter(f"{owner}.sdk_library must be a file name, got {sdk_library!r}")
        self.sdk_library = sdk_library
        if on_status is not None and not callable(on_status):
            raise InvalidParameter(f"{owner}.on_status must be callable, got {on_status!r}")
        self._on_status = _stderr if on_status is None else on_status
        self.name = ""  # the SDK's device name once open
        self.realtime = False  # the servo thread got real-time scheduling
        self._servo: NativeServo | None = None
        self._write_lock = threading.Lock()
        self._held = np.zeros(6)  # the wrench held for the servo [N, N m] in D
        self._locks = np.zeros(6, dtype=bool)
        self._status: DeviceStatus | None = None
        self._last_stamp = -math.inf

    @property
    def R_wrist_zero(self) -> np.ndarray:
        """The wrist's rest frame: as given, else the profile's ``wrist_rest``."""
        if self._R_wrist_zero_given is not None:
            return self._R_wrist_zero_given
        return so3_exp(np.array(self.profile.wrist_rest, dtype=float))

    # ------------------------------------------------------------------ open / close
    def open(self) -> None:
        """Load the SDK, open the device, check and configure it, start the servo.

        Raises:
            DeviceUnavailable: no SDK library or C compiler, no device, it does not open, it is not
                calibrated, or it refuses a setting (each with one line saying what to do).
            InvalidConfiguration: the profile renders torque but the device has no active wrist.
        """
        if self._servo is not None:
            return
        servo = NativeServo(find_sdk_library(self.sdk_library), self.device_index)
        try:
            self.name = servo.name or "device"
            if self._auto_profile:
                self.profile = profile_for_device_type(servo.device_type, servo.name)
            if self.profile.renders_torque and not servo.has_active_wrist:
                raise InvalidConfiguration(f"profile {self.profile.name} renders torque but the {self.name} has no "
                                           "active wrist; use a profile with max_torque=0 (e.g. omega.6)")
            self._has_wrist = servo.has_wrist
            config = ServoConfig(period=self.profile.dt, wrench_timeout=self.wrench_timeout,
                                 max_force=self.profile.max_force, max_torque=self.profile.max_torque,
                                 gravity=int(self.gravity_compensation),
                                 watchdog=int(round(self.watchdog / WATCHDOG_STEP)),
                                 auto_init=int(self.auto_init), realtime=int(self.want_realtime))
            with self._write_lock:
                self._held = np.zeros(6)
            servo.start(config)
        except BaseException:
            servo.close()
            raise
        self._servo = servo
        self.realtime = servo.realtime
        if self.want_realtime and not self.realtime:
            self._on_status(f"the Force Dimension {self.name}'s servo runs without real-time scheduling (not "
                            "permitted): give the user an rtprio limit or CAP_SYS_NICE for a steady 1 kHz "
                            "(docs/devices.md)")
        self._status = None
        self._report_status(servo.read())

    def close(self) -> None:
        """Stop the servo, send zero force, disable forces and close the device."""
        servo, self._servo = self._servo, None
        if servo is not None:
            servo.close()

    def __enter__(self) -> ForceDimensionDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ HapticDevice
    def read(self) -> DeviceSample:
        """The newest servo sample, in M.

        Raises:
            DeviceError: the device is not open.
            DeviceLost: the servo stopped (a read or write failed).
        """
        raw = self._require_open().read()
        self._last_stamp = raw.stamp
        self._report_status(raw)
        R = self.R_M_device
        p_D = np.array(raw.p[:])
        R_D = np.array(raw.R[:]).reshape(3, 3)
        twist = np.concatenate([R @ np.array(raw.v[:]), R @ np.array(raw.w[:])])
        buttons = int(raw.buttons)
        if self.gripper_button is None:
            gripper = False
        elif self.gripper_toggle:
            gripper = raw.presses[self.gripper_button] % 2 == 1
        else:
            gripper = bool((buttons >> self.gripper_button) & 1)
        clutch = self.clutch_button is not None and bool((buttons >> self.clutch_button) & 1)
        return DeviceSample(raw.stamp, twist, R @ p_D, R @ (R_D @ self.R_wrist_zero.T) @ R.T,
                            clutch=clutch, gripper=gripper)

    def write_wrench(self, wrench: np.ndarray) -> None:
        """Hold the wrench ``[f (N), tau (N m)]`` (6,) in M, clamped at the device's rating
        (:func:`hsc.devices.saturation.rated_wrench`) and turned into D; the servo sends it every
        period until the next one (or zero after ``wrench_timeout``).

        Raises:
            InvalidConfiguration: not 6 finite numbers (nothing reaches the device).
            DeviceError: the device is not open. DeviceLost: the servo stopped.
        """
        wrench_M = rated_wrench(finite_vector(wrench, 6, "master wrench"), self.profile)
        servo = self._require_open()
        R_T = self.R_M_device.T
        held = np.concatenate([R_T @ wrench_M[:3], R_T @ wrench_M[3:]])
        with self._write_lock:
            self._held = held
            servo.set_wrench(held, time.monotonic())
        servo.read()  # raises DeviceLost once the servo stopped

    def set_axis_locks(self, mask: np.ndarray) -> None:
        """Accepted and stored, not rendered: this backend renders no lock springs (the controller's
        selection of the locked components still applies)."""
        locks = np.array(mask, dtype=bool)
        if locks.shape != (6,):
            raise InvalidConfiguration(f"axis lock mask must be 6 booleans (vx vy vz wx wy wz), got shape "
                                       f"{locks.shape}")
        self._locks = locks

    def sample_age(self, now: float) -> float:
        servo = self._servo
        if servo is None:
            return math.inf
        try:
            return now - servo.read().stamp
        except DeviceError:
            return now - self._last_stamp

    # ------------------------------------------------------------------ what the servo does
    @property
    def status(self) -> DeviceStatus | None:
        """The device's force status at the last :meth:`read` (None before :meth:`open`)."""
        return self._status

    @property
    def held_wrench_device(self) -> np.ndarray:
        """The wrench held for the servo, (6,) [N, N m] in the device frame D."""
        with self._write_lock:
            return self._held.copy()

    def servo_sample(self) -> ServoSample:
        """The servo's raw newest sample (device frame, what it sent, its tick and overrun counts)."""
        return self._require_open().read()

    def _require_open(self) -> NativeServo:
        if self._servo is None:
            raise DeviceError("the Force Dimension device is not open; call open() first")
        return self._servo

    def _report_status(self, raw: ServoSample) -> None:
        status = DeviceStatus(bool(raw.forces_on), bool(raw.brake_on), int(raw.force_off_cause))
        before, self._status = self._status, status
        if before is None and status.rendering:
            return
        if before is None or before.rendering != status.rendering or (
                not status.rendering and before != status):
            self._on_status(status.line(self.name))


def from_run(context: DeviceContext) -> ForceDimensionDevice:
    """``hsc run --device forcedimension``: the keyword arguments of :class:`ForceDimensionDevice`
    from ``--device-option KEY=VALUE`` and the ``[device]`` table of ``--ros2-config``
    (``device_index``, ``gripper_button``, ``clutch_button``, ``R_M_device``, ``R_wrist_zero``,
    ``profile``, ...). The profile defaults to the omega.6's (the device's own limits, not the
    parameters' profile); "auto" is refused here, as the controller's limits are fixed before the
    device opens."""
    options = dict(context.options)
    profile = options.pop("profile", "omega.6")
    if isinstance(profile, str) and profile.strip().lower() == "auto":
        raise InvalidParameter("--device forcedimension: profile auto is not available in hsc run (the cue's limits "
                               "are set before the device opens); give its profile: omega.6, sigma.7 or lambda.7")
    if not isinstance(profile, str):
        raise InvalidParameter(f"--device forcedimension: profile must be a name ({', '.join(DEVICE_PROFILES)}), "
                               f"got {profile!r}")
    if "on_status" in options:
        raise InvalidParameter("--device forcedimension: on_status is not an option of hsc run")
    return keyword_options(ForceDimensionDevice, "device", options, profile=device_profile(profile))
