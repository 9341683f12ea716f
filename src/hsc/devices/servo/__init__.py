"""The native device servo of the Force Dimension backend (``fdservo.c`` in this folder).

The servo is a C thread that loads the vendor's SDK library (libdrd) and serves the device at
its own rate, outside Python's interpreter lock: the controller, the plant and the executor can
hold the interpreter for as long as they like without delaying a force refresh. This module builds
the C source with the system C compiler the first time it is needed (into a cache folder, keyed by
the source's hash, so an edited source is rebuilt), loads it with ctypes and wraps it in
:class:`NativeServo`. Frames here are the device's (D) and units SI; the mapping to hsc's master
frame is :mod:`hsc.devices.forcedimension`'s.
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

from hsc.errors import DeviceLost, DeviceUnavailable

__all__ = ["SDK_SOURCE", "NativeServo", "ServoConfig", "ServoSample", "find_sdk_library", "servo_library"]

SDK_SOURCE = Path(__file__).with_name("fdservo.c")
_API_VERSION = 1
_lock = threading.Lock()
_library: ctypes.CDLL | None = None


class ServoConfig(ctypes.Structure):
    """``hsc_fd_config`` of fdservo.c."""

    _fields_ = [("period", ctypes.c_double), ("wrench_timeout", ctypes.c_double), ("max_force", ctypes.c_double),
                ("max_torque", ctypes.c_double), ("gravity", ctypes.c_int), ("watchdog", ctypes.c_int),
                ("auto_init", ctypes.c_int), ("realtime", ctypes.c_int)]


class ServoSample(ctypes.Structure):
    """``hsc_fd_sample`` of fdservo.c: one servo reading in D, and what was sent."""

    _fields_ = [("stamp", ctypes.c_double), ("p", ctypes.c_double * 3), ("R", ctypes.c_double * 9),
                ("v", ctypes.c_double * 3), ("w", ctypes.c_double * 3), ("sent", ctypes.c_double * 6),
                ("buttons", ctypes.c_uint), ("forces_on", ctypes.c_int), ("brake_on", ctypes.c_int),
                ("force_off_cause", ctypes.c_int), ("wrench_fresh", ctypes.c_int), ("capped", ctypes.c_int),
                ("presses", ctypes.c_uint32 * 32), ("ticks", ctypes.c_uint64), ("overruns", ctypes.c_uint64),
                ("max_interval", ctypes.c_double)]


def _cache_dir() -> Path:
    base = os.environ.get("HSC_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "hsc")
    return Path(base)


def _build(source: Path, target: Path) -> None:
    compiler = os.environ.get("CC") or "cc"
    if shutil.which(compiler) is None:
        raise DeviceUnavailable(f"the Force Dimension servo is compiled at first use and no C compiler ({compiler}) "
                                "was found: install one (Debian/Ubuntu: apt-get install gcc)")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=target.stem, suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        result = subprocess.run([compiler, "-O2", "-shared", "-fPIC", "-pthread", "-o", partial, str(source),
                                 "-ldl", "-lm"], capture_output=True, text=True)
        if result.returncode != 0:
            first = (result.stderr.strip().splitlines() or ["no message"])[0]
            raise DeviceUnavailable(f"the Force Dimension servo did not compile ({first})")
        os.replace(partial, target)  # atomic: a concurrent build finds a whole library or none
    finally:
        if os.path.exists(partial):
            os.unlink(partial)


def servo_library() -> ctypes.CDLL:
    """The compiled servo (built on first use), with its functions' prototypes set."""
    global _library
    with _lock:
        if _library is not None:
            return _library
        if not sys.platform.startswith("linux"):
            raise DeviceUnavailable("the Force Dimension servo is built for Linux only here (it uses POSIX "
                                    "threads, clock_nanosleep and dlopen)")
        digest = hashlib.sha256(SDK_SOURCE.read_bytes()).hexdigest()[:16]
        target = _cache_dir() / f"fdservo-{platform.machine()}-{digest}.so"
        if not target.is_file():
            _build(SDK_SOURCE, target)
        lib = ctypes.CDLL(str(target))
        if lib.hsc_fd_api_version() != _API_VERSION or lib.hsc_fd_sample_size() != ctypes.sizeof(ServoSample) \
                or lib.hsc_fd_config_size() != ctypes.sizeof(ServoConfig):
            raise DeviceUnavailable(f"the compiled servo {target.name} does not match this hsc; delete it to rebuild")
        handle = ctypes.c_void_p
        text = ctypes.c_char_p
        lib.hsc_fd_open.argtypes = [text, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.hsc_fd_open.restype = handle
        lib.hsc_fd_start.argtypes = [handle, ctypes.POINTER(ServoConfig), ctypes.c_char_p, ctypes.c_int]
        lib.hsc_fd_start.restype = ctypes.c_int
        lib.hsc_fd_read.argtypes = [handle, ctypes.POINTER(ServoSample)]
        lib.hsc_fd_read.restype = ctypes.c_int
        lib.hsc_fd_set_wrench.argtypes = [handle, ctypes.POINTER(ctypes.c_double), ctypes.c_double]
        lib.hsc_fd_set_wrench.restype = None
        lib.hsc_fd_close.argtypes = [handle]
        lib.hsc_fd_close.restype = None
        lib.hsc_fd_failure.argtypes = [handle]
        lib.hsc_fd_failure.restype = text
        lib.hsc_fd_device_name.argtypes = [handle, ctypes.c_char_p, ctypes.c_int]
        lib.hsc_fd_device_name.restype = None
        lib.hsc_fd_stall_once.argtypes = [handle, ctypes.c_double]
        lib.hsc_fd_stall_once.restype = None
        for name in ("hsc_fd_device_type", "hsc_fd_has_wrist", "hsc_fd_has_active_wrist", "hsc_fd_realtime"):
            getattr(lib, name).argtypes = [handle]
            getattr(lib, name).restype = ctypes.c_int
        _library = lib
        return lib


def find_sdk_library(path: str | None = None) -> str:
    """The SDK library to load: ``path`` when given, else where the vendor's installation puts it
    (``$FDSDK/lib/release/<platform>/libdrd.so.*``, ``~/.local/lib``, ``/usr/local/lib``), else the
    dynamic loader's ``libdrd.so``."""
    if path is not None:
        if not os.path.isfile(path):
            raise DeviceUnavailable(f"the Force Dimension SDK library {path} does not exist")
        return str(path)
    candidates: list[str] = []
    root = os.environ.get("FDSDK")
    if root:
        folder = os.path.join(root, "lib", "release", f"lin-{platform.machine()}-gcc")
        candidates += sorted(glob.glob(os.path.join(folder, "libdrd.so*")), reverse=True)
    for folder in (os.path.join(os.path.expanduser("~"), ".local", "lib"), os.path.join(os.sep, "usr", "local", "lib")):
        candidates += sorted(glob.glob(os.path.join(folder, "libdrd.so*")), reverse=True)
    return candidates[0] if candidates else "libdrd.so"


def _text(buffer: ctypes.Array[ctypes.c_char]) -> str:
    return buffer.value.decode("utf-8", "replace")


class NativeServo:
    """One opened device served by the C thread. ``open`` -> (``start`` | ``close``)."""

    def __init__(self, library: str, index: int | None) -> None:
        self._lib = servo_library()
        error = ctypes.create_string_buffer(512)
        handle = self._lib.hsc_fd_open(library.encode(), -1 if index is None else int(index), error, len(error))
        if not handle:
            raise DeviceUnavailable(_text(error))
        self._handle: int | None = handle
        self._wrench = (ctypes.c_double * 6)()
        self._write_lock = threading.Lock()
        name = ctypes.create_string_buffer(128)
        self._lib.hsc_fd_device_name(handle, name, len(name))
        self.name = _text(name)
        self.device_type = int(self._lib.hsc_fd_device_type(handle))
        self.has_wrist = bool(self._lib.hsc_fd_has_wrist(handle))
        self.has_active_wrist = bool(self._lib.hsc_fd_has_active_wrist(handle))

    def start(self, config: ServoConfig) -> None:
        """Configure the device and start the thread; DeviceUnavailable with the servo's one line."""
        error = ctypes.create_string_buffer(512)
        if self._lib.hsc_fd_start(self._require(), ctypes.byref(config), error, len(error)) < 0:
            raise DeviceUnavailable(_text(error))

    @property
    def realtime(self) -> bool:
        """Whether the servo thread got the real-time (SCHED_FIFO) scheduling it asks for."""
        return bool(self._lib.hsc_fd_realtime(self._require()))

    def read(self) -> ServoSample:
        """A copy of the newest sample; DeviceLost (the servo's reason) once it stopped."""
        out = ServoSample()
        if self._lib.hsc_fd_read(self._require(), ctypes.byref(out)) < 0:
            failure = (self._lib.hsc_fd_failure(self._require()) or b"").decode("utf-8", "replace")
            raise DeviceLost(failure or "the servo stopped")
        return out

    def set_wrench(self, wrench_D: np.ndarray, stamp: float) -> None:
        """Hold ``[f, tau]`` (6,) in D from ``stamp`` [s, CLOCK_MONOTONIC] on."""
        with self._write_lock:
            for i in range(6):
                self._wrench[i] = float(wrench_D[i])
            self._lib.hsc_fd_set_wrench(self._require(), self._wrench, float(stamp))

    def stall_once(self, seconds: float) -> None:
        """Tests only: the servo thread sleeps ``seconds`` once (a host that stops)."""
        self._lib.hsc_fd_stall_once(self._require(), float(seconds))

    def close(self) -> None:
        handle, self._handle = self._handle, None
        if handle:
            self._lib.hsc_fd_close(handle)

    def _require(self) -> int:
        if not self._handle:
            raise DeviceLost("the Force Dimension servo is closed")
        return self._handle
