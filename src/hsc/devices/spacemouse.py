"""A 3Dconnexion SpaceMouse as a :class:`~hsc.devices.base.HapticDevice`: a spring-centred 6-DoF
*rate* device without force output, through ``pyspacemouse`` (extra ``haptic-shared-control[spacemouse]``), which
talks to the device over raw HID through the system's hidapi library (Debian/Ubuntu package
``libhidapi-hidraw0``; macOS ``hidapi`` from Homebrew). Not tried on a device here: the tests use a
stand-in of ``pyspacemouse`` (``tests/standin_pyspacemouse.py``), see docs/devices.md.

Frames and units
----------------
The device is opened in pyspacemouse's raw HID convention (USB HID usage tables): x to the
operator's right, y toward the operator, z down, roll/pitch/yaw about those x/y/z, each axis a
deflection in about [-1, 1]. hsc's master frame M for a desk device (docs/devices.md, shared with the
Force Dimension backend) is x away from the operator, y to the operator's left, z up, so
``R_M_hid = [[0, -1, 0], [-1, 0, 0], [0, 0, -1]]`` (a proper rotation) maps both the translation and
the rotation triple. Pushing the cap away from you is +x in M, lifting it +z, twisting it
counter-clockwise seen from above +yaw (about +z).

Reading -> twist (:func:`axes_to_twist`): each axis of M is clipped to [-1, 1] (non-finite axes read
as 0), passes a per-axis dead band (0 below ``dead_band``, then linear up to 1 at full deflection:
a per-axis band also removes the small cross-talk of a SpaceMouse cap), and scales the largest rates:
``u_m = [max_linear_rate * s_v (m/s), max_angular_rate * s_w (rad/s)]`` in M. Components locked by
:meth:`SpaceMouseDevice.set_axis_locks` are zeroed.

Buttons (a documented choice): button 0 (left) toggles "close the gripper" on each press; button 1
(right), where there is one, is a clutch held down (the cap can be touched without moving the arm).
Both indices are parameters (None disables).

A thread polls the device (``poll_hz``, 500 Hz by default) and, at each poll, **drains every
pending HID report** (pyspacemouse processes one report per ``read()``; a report's arrival shows
as a new ``state.t``), so no backlog builds. The twist is the last report's deflection **only while
reports arrive**: when none arrived for ``report_timeout`` (a wireless cap out of range, a stalled
HID layer) the twist reads zero, whatever the last deflection was. A cap at rest sends nothing and
reads zero either way; the assumption that a deflected cap keeps sending reports (at its own rate,
about every 8-16 ms) was not checked on a device. Each sample is stamped with ``time.monotonic()``
at the poll (the device still answers, so :meth:`SpaceMouseDevice.read` never blocks) and carries
the last report's arrival as ``header_stamp``.

**The unplug.** pyspacemouse's ``connected`` stays True when the device is unplugged and its reads
may keep returning the old state; so besides a read that raises, the reader asks the HID handle
underneath (easyhid's ``is_connected``, a zero-length read) every ``1 / unplug_check_hz``. Either
makes the next :meth:`~SpaceMouseDevice.read` raise :class:`hsc.errors.DeviceLost`.

**One driver.** ``hsc run --device spacemouse`` reads it as a :class:`~hsc.devices.base.HapticDevice`;
``hsc teleop`` (:mod:`hsc.teleop.spacemouse`) opens the same class with ``on_poll``, a callable the
reader thread calls with every :class:`SpaceMouseReading` (deflections in M, buttons, whether
reports arrive, the failure when lost).
"""

from __future__ import annotations

import contextlib
import ctypes.util
import dataclasses
import importlib
import importlib.util
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hsc.devices.backends import DeviceContext, keyword_options
from hsc.devices.base import DeviceSample
from hsc.devices.profiles import DEFAULT_DEVICE, DeviceProfile, device_profile
from hsc.errors import DeviceError, DeviceLost, DeviceUnavailable, InvalidConfiguration, InvalidParameter
from hsc.validation import finite_vector, require_positive, require_range

__all__ = ["R_M_HID", "SpaceMouseDevice", "SpaceMouseReading", "axes_to_twist", "from_run", "hid_axes_to_master",
           "normalised_axes"]

# HID axes (x right, y toward the operator, z down) -> M (x away from the operator, y left, z up).
R_M_HID = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

_INSTALL = "pip install 'haptic-shared-control[spacemouse]'"


def normalised_axes(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """One SpaceMouse reading as (6,) deflections in [-1, 1], in the reading's own axes: each axis
    clipped, non-finite axes read as 0 (a glitch must not move the arm)."""
    axes = np.array([x, y, z, roll, pitch, yaw], dtype=float)
    return np.clip(np.nan_to_num(axes, nan=0.0, posinf=0.0, neginf=0.0), -1.0, 1.0)


def hid_axes_to_master(axes_hid: np.ndarray) -> np.ndarray:
    """(6,) deflections in pyspacemouse's HID axes -> the same deflections in M (``R_M_HID``)."""
    return np.concatenate([R_M_HID @ axes_hid[:3], R_M_HID @ axes_hid[3:]])


def axes_to_twist(axes_M: np.ndarray, max_linear_rate: float, max_angular_rate: float,
                  dead_band: float) -> np.ndarray:
    """Deflections (6,) in [-1, 1] (M axes) -> u_m (6,) [m/s, rad/s]: per-axis dead band, rescaled so
    the rate grows from 0 at the band's edge to the full rate at full deflection."""
    a = np.clip(np.asarray(axes_M, dtype=float), -1.0, 1.0)
    shaped = np.sign(a) * np.maximum(np.abs(a) - dead_band, 0.0) / (1.0 - dead_band)
    return np.concatenate([max_linear_rate * shaped[:3], max_angular_rate * shaped[3:]])


def _hidapi_found() -> bool:
    """Whether the system hidapi library that pyspacemouse's HID layer loads is there."""
    if sys.platform.startswith("linux"):
        return ctypes.util.find_library("hidapi-hidraw") is not None
    if sys.platform == "darwin":
        return ctypes.util.find_library("hidapi") is not None
    return True  # Windows: the DLL search is the HID layer's own; its error is reported at open


def _hidapi_hint() -> str:
    if sys.platform == "darwin":
        return "install the system hidapi library (macOS: brew install hidapi)"
    return "install the system hidapi library (Debian/Ubuntu: apt-get install libhidapi-hidraw0)"


@dataclasses.dataclass(frozen=True)
class SpaceMouseReading:
    """One poll of the SpaceMouse, as ``on_poll`` receives it (from the reader thread)."""

    stamp: float  # [s] time.monotonic() of the poll
    axes: np.ndarray  # (6,) deflections in [-1, 1] in M (zero while no report arrives)
    buttons: tuple[bool, ...]  # pressed, by index
    fresh: bool  # a report arrived within report_timeout
    failure: str | None = None  # the device is lost (the last call)


_MAX_DRAIN = 256  # reports processed at most in one poll


def _button_index(value: int | None, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidParameter(f"SpaceMouseDevice.{what} must be None or a button index >= 0, got {value!r}")
    return value


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


class SpaceMouseDevice:
    """``SpaceMouseDevice(max_linear_rate=0.10, max_angular_rate=0.6, dead_band=0.08, ...)``.

    Args:
        max_linear_rate: [m/s] |u_m| per translational axis at full deflection.
        max_angular_rate: [rad/s] |u_m| per rotational axis at full deflection.
        dead_band: [-] per-axis deflection below which the rate is zero, in [0, 0.5].
        gripper_button: button index that toggles the gripper (None: no gripper button).
        clutch_button: button index held as the clutch (None: no clutch).
        device: pyspacemouse device name to open (None: the first supported one); device_index: which
            of several of that kind.
        poll_hz: [Hz] polling rate of the reader thread.
        report_timeout: [s] no HID report for this long reads as a zero twist.
        unplug_check_hz: [Hz] how often the HID handle is asked whether the device is still there.
        on_poll: called from the reader thread with each :class:`SpaceMouseReading`.
        profile: the hsc profile reported to the loop (its force limits are unused: no force output).
        clock: the loop clock (``time.monotonic``) used to stamp samples.
    """

    renders_force = False

    def __init__(self, max_linear_rate: float = 0.10, max_angular_rate: float = 0.6, dead_band: float = 0.08, *,
                 gripper_button: int | None = 0, clutch_button: int | None = 1, device: str | None = None,
                 device_index: int = 0, poll_hz: float = 500.0, report_timeout: float = 0.2,
                 unplug_check_hz: float = 5.0, profile: DeviceProfile | str = DEFAULT_DEVICE,
                 on_poll: Callable[[SpaceMouseReading], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        owner = "SpaceMouseDevice"
        require_positive(owner, "max_linear_rate", max_linear_rate)
        require_positive(owner, "max_angular_rate", max_angular_rate)
        require_range(owner, "dead_band", dead_band, 0.0, 0.5)
        require_positive(owner, "poll_hz", poll_hz)
        require_positive(owner, "report_timeout", report_timeout)
        require_positive(owner, "unplug_check_hz", unplug_check_hz)
        if on_poll is not None and not callable(on_poll):
            raise InvalidParameter(f"{owner}.on_poll must be callable, got {on_poll!r}")
        self.max_linear_rate = float(max_linear_rate)
        self.max_angular_rate = float(max_angular_rate)
        self.dead_band = float(dead_band)
        self.gripper_button = _button_index(gripper_button, "gripper_button")
        self.clutch_button = _button_index(clutch_button, "clutch_button")
        if self.gripper_button is not None and self.gripper_button == self.clutch_button:
            raise InvalidParameter(f"{owner}: gripper_button and clutch_button must differ")
        if isinstance(device_index, bool) or not isinstance(device_index, int) or device_index < 0:
            raise InvalidParameter(f"{owner}.device_index must be an int >= 0, got {device_index!r}")
        self.device_name, self.device_index = device, device_index
        self.poll_period = 1.0 / float(poll_hz)
        self.report_timeout = float(report_timeout)
        self.unplug_period = 1.0 / float(unplug_check_hz)
        self._on_poll = on_poll
        self._last_t: object = None  # pyspacemouse's state.t of the last report processed
        self._last_report = -math.inf  # [s] when the last report arrived
        self._axes_M = np.zeros(6)
        self._buttons: tuple[bool, ...] = ()
        self._next_unplug_check = -math.inf
        self.profile: DeviceProfile = profile if isinstance(profile, DeviceProfile) else device_profile(profile)
        self._clock = clock
        self.name = ""
        self._mouse: Any = None
        self._lock = threading.Lock()
        self._sample: DeviceSample | None = None
        self._failure: str | None = None
        self._locks = np.zeros(6, dtype=bool)
        self._gripper_closed = False
        self._gripper_before = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ open / close
    def open(self) -> None:
        """Open the SpaceMouse and start the reader thread.

        Raises:
            DeviceUnavailable: pyspacemouse or the system hidapi library missing, or no SpaceMouse.
        """
        if self._mouse is not None:
            return
        try:
            found = importlib.util.find_spec("pyspacemouse") is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            raise DeviceUnavailable(f"pyspacemouse is not installed: {_INSTALL}")
        if not _hidapi_found():
            raise DeviceUnavailable(f"pyspacemouse needs the system hidapi library: {_hidapi_hint()}")
        try:
            pyspacemouse = importlib.import_module("pyspacemouse")
        except (ImportError, OSError) as exc:
            raise DeviceUnavailable(f"pyspacemouse could not be loaded ({_first_line(exc)}); {_hidapi_hint()}") from exc
        convention = getattr(getattr(pyspacemouse, "AxisConvention", None), "HID", None)
        if convention is None:
            raise DeviceUnavailable(f"pyspacemouse 2.1 or later is needed (axis conventions): {_INSTALL}")
        try:
            mouse = pyspacemouse.open(device=self.device_name, device_index=self.device_index,
                                      axis_convention=convention)
        except Exception as exc:  # pyspacemouse raises RuntimeError/ValueError/OSError for these
            text = str(exc)
            if "HID API" in text:
                raise DeviceUnavailable(f"pyspacemouse found no usable HID library; {_hidapi_hint()}") from exc
            if "not found" in text or "No connected" in text:
                raise DeviceUnavailable("no SpaceMouse found: plug it in and allow access to its hidraw device "
                                        "(a udev rule for the 3Dconnexion vendor id)") from exc
            raise DeviceUnavailable(f"the SpaceMouse did not open ({_first_line(exc)})") from exc
        if mouse is None:
            raise DeviceUnavailable("no SpaceMouse found: plug it in")
        self._mouse = mouse
        self.name = str(getattr(mouse, "name", "") or "")
        self._failure = None
        self._gripper_closed = self._gripper_before = False
        self._last_t, self._last_report, self._next_unplug_check = None, -math.inf, -math.inf
        self._axes_M, self._buttons = np.zeros(6), ()
        try:
            self._poll()  # the first sample exists once open() returns
        except DeviceLost as exc:
            self.close()
            raise DeviceUnavailable(f"the SpaceMouse opened but could not be read ({exc})") from exc
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="hsc-spacemouse-reader", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        mouse, self._mouse = self._mouse, None
        if mouse is not None:
            with contextlib.suppress(Exception):  # best effort: the device may already be gone
                mouse.close()

    def __enter__(self) -> SpaceMouseDevice:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ HapticDevice
    def read(self) -> DeviceSample:
        """The newest sample: u_m in M, no pose (zero position, identity rotation), the buttons.

        Raises:
            DeviceError: not open. DeviceLost: a read failed since open.
        """
        if self._mouse is None:
            raise DeviceError("the SpaceMouse is not open; call open() first")
        with self._lock:
            failure, sample = self._failure, self._sample
        if failure is not None:
            raise DeviceLost(failure)
        assert sample is not None  # open() took the first sample
        locks = self._locks
        if locks.any():
            twist = sample.twist.copy()
            twist[locks] = 0.0
            sample = dataclasses.replace(sample, twist=twist)
        return sample

    def write_wrench(self, wrench: np.ndarray) -> None:
        """A SpaceMouse renders no force: the wrench is checked (a bad one is a bug upstream) and dropped."""
        finite_vector(wrench, 6, "master wrench")

    def set_axis_locks(self, mask: np.ndarray) -> None:
        """Zero the masked components of u_m ([vx vy vz wx wy wz] in M) in every sample read from now on."""
        locks = np.array(mask, dtype=bool)
        if locks.shape != (6,):
            raise InvalidConfiguration(f"axis lock mask must be 6 booleans (vx vy vz wx wy wz), got shape "
                                       f"{locks.shape}")
        self._locks = locks

    def sample_age(self, now: float) -> float:
        sample = self._sample
        return math.inf if sample is None else now - sample.stamp

    # ------------------------------------------------------------------ reader
    def _poll(self) -> None:
        mouse = self._mouse
        now = float(self._clock())
        try:
            arrived = self._drain(mouse)
            connected = bool(getattr(mouse, "connected", True))
            if connected and now >= self._next_unplug_check:
                self._next_unplug_check = now + self.unplug_period
                connected = _hid_connected(mouse)
        except Exception as exc:
            raise DeviceLost(f"the SpaceMouse stopped answering ({_first_line(exc)})") from exc
        if not connected:
            raise DeviceLost("the SpaceMouse was disconnected (unplugged)")
        stamp = float(self._clock())
        if arrived:
            self._last_report = stamp
        fresh = stamp - self._last_report <= self.report_timeout
        axes_M = self._axes_M if fresh else np.zeros(6)
        twist = axes_to_twist(axes_M, self.max_linear_rate, self.max_angular_rate, self.dead_band)
        pressed = self._buttons
        clutch = self.clutch_button is not None and self.clutch_button < len(pressed) and pressed[self.clutch_button]
        grip = self.gripper_button is not None and self.gripper_button < len(pressed) and pressed[self.gripper_button]
        if grip and not self._gripper_before:
            self._gripper_closed = not self._gripper_closed
        self._gripper_before = grip
        sample = DeviceSample(stamp, twist, clutch=bool(clutch), gripper=self._gripper_closed,
                              header_stamp=self._last_report if math.isfinite(self._last_report) else None)
        with self._lock:
            self._sample = sample
        if self._on_poll is not None:
            self._on_poll(SpaceMouseReading(stamp, axes_M.copy(), pressed, fresh))

    def _drain(self, mouse: Any) -> bool:
        """Process every pending report (each ``read()`` takes at most one); whether one arrived.
        The last report's deflection (M) and buttons are kept."""
        arrived = False
        for _ in range(_MAX_DRAIN):
            state = mouse.read()
            t = getattr(state, "t", None)
            if not isinstance(t, int | float) or t < 0 or t == self._last_t:  # t < 0: no report yet
                break
            self._last_t, arrived = t, True
            self._axes_M = hid_axes_to_master(normalised_axes(state.x, state.y, state.z, state.roll, state.pitch,
                                                              state.yaw))
            self._buttons = tuple(bool(b) for b in (getattr(state, "buttons", ()) or ()))
        return arrived

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._poll()
            except Exception as exc:  # lost, or a malformed state (reported as a lost device)
                message = (str(exc) if isinstance(exc, DeviceLost)
                           else f"the SpaceMouse reader failed ({_first_line(exc)})")
                with self._lock:
                    self._failure = message
                if self._on_poll is not None:
                    with contextlib.suppress(Exception):  # the listener's own trouble must not hide the loss
                        self._on_poll(SpaceMouseReading(float(self._clock()), np.zeros(6), (), False, message))
                return
            self._stop.wait(self.poll_period)


def _hid_connected(mouse: Any) -> bool:
    """Whether the HID handle under a pyspacemouse device still reaches it (easyhid's
    ``is_connected``: a zero-length read that fails once the device is gone); True when the
    handle does not say."""
    handle = getattr(mouse, "_device", None)
    check = getattr(handle, "is_connected", None)
    return True if check is None else bool(check())


def from_run(context: DeviceContext) -> SpaceMouseDevice:
    """``hsc run --device spacemouse``: a SpaceMouse with the keyword options of :class:`SpaceMouseDevice`
    from ``--device-option`` and ``--ros2-config [device]`` (rates, dead band, buttons, device,
    report_timeout, ...); it renders no force."""
    options = dict(context.options)
    if "on_poll" in options:
        raise InvalidParameter("--device spacemouse: on_poll is not an option of hsc run")
    if "profile" in options:
        options["profile"] = device_profile(str(options["profile"]))
    return keyword_options(SpaceMouseDevice, "device", {k: v for k, v in options.items() if k != "profile"},
                           **({"profile": options["profile"]} if "profile" in options else {}))
