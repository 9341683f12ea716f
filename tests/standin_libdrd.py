"""Builds and drives the STAND-IN of the Force Dimension SDK library (``tests/native/standin_libdrd.c``).

:func:`build` compiles it with the C compiler into ``folder/lib/release/lin-<machine>-gcc/libdrd.so.3.17.1``
(where the vendor's installation puts it, so ``FDSDK=folder`` finds it), adding a stub for every
other function the installed ``forcedimension-core`` bindings bind: the real bindings load it too.
:class:`StandInSDK` is the test's handle on the scripted device (state in the device frame D).
"""

from __future__ import annotations

import ctypes
import importlib.util
import platform
import re
import subprocess
from pathlib import Path

SOURCE = Path(__file__).with_name("native") / "standin_libdrd.c"
OMEGA6_RIGHT = 34  # forcedimension_core.constants.DeviceType values
SIGMA7_RIGHT = 104
FALCON = 60
FORCEOFF_BUTTON, FORCEOFF_VELOCITY, FORCEOFF_WATCHDOG = 1, 2, 3


def bindings_symbols() -> set[str]:
    """The C functions the installed forcedimension-core bindings bind (empty when not installed)."""
    try:
        spec = importlib.util.find_spec("forcedimension_core")
    except (ImportError, ValueError):
        return set()
    if spec is None or not spec.submodule_search_locations:
        return set()
    root = Path(next(iter(spec.submodule_search_locations)))
    names: set[str] = set()
    for path in root.rglob("*.py"):
        names |= set(re.findall(r"_runtime\._lib(?:dhd|drd)\.(\w+)", path.read_text()))
    return names


def defined_functions(source: str) -> set[str]:
    return set(re.findall(r"^[A-Za-z_][\w \*]*?\b(\w+)\([^;]*\)\s*\{", source, flags=re.M))


def build(folder: Path) -> Path:
    """Compile the stand-in (with stubs) into ``folder`` in the SDK's layout; its path."""
    source = SOURCE.read_text()
    stubs = sorted(bindings_symbols() - defined_functions(source))
    lib_dir = folder / "lib" / "release" / f"lin-{platform.machine()}-gcc"
    lib_dir.mkdir(parents=True, exist_ok=True)
    stub_file = folder / "standin_stubs.c"
    stub_file.write_text("/* every other SDK function the bindings bind: not implemented, returns -1 */\n"
                         + "".join(f"int {name}(void) {{ return -1; }}\n" for name in stubs))
    target = lib_dir / "libdrd.so.3.17.1"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-pthread", "-o", str(target), str(SOURCE), str(stub_file),
                    "-lm"], check=True, capture_output=True, text=True)
    return target


class StandInSDK:
    """The test's handles on the stand-in (the same library the servo loads: one state)."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)
        self.lib = ctypes.CDLL(self.path)
        d3 = ctypes.c_double * 3
        self._d3, self._d9 = d3, ctypes.c_double * 9
        self.lib.standin_set_device.argtypes = [ctypes.c_int, ctypes.c_char_p] + [ctypes.c_int] * 4
        self.lib.standin_force.argtypes = [ctypes.c_long, ctypes.POINTER(ctypes.c_double)]
        self.lib.standin_force_count.restype = ctypes.c_long
        self.lib.standin_set_buttons.argtypes = [ctypes.c_uint]
        self.reset()

    def reset(self) -> None:
        self.lib.standin_reset()

    def set_device(self, device_type: int = OMEGA6_RIGHT, name: str = "omega.6", wrist: bool = True,
                   active_wrist: bool = False, count: int = 1, open_result: int = 0) -> None:
        self.lib.standin_set_device(device_type, name.encode(), int(wrist), int(active_wrist), count, open_result)

    def set_pose(self, p=(0.0, 0.0, 0.0), R=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))) -> None:
        self.lib.standin_set_pose(self._d3(*p), self._d9(*[float(x) for row in R for x in row]))

    def set_velocity(self, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> None:
        self.lib.standin_set_velocity(self._d3(*v), self._d3(*w))

    def set_buttons(self, mask: int) -> None:
        self.lib.standin_set_buttons(mask)

    def set_failures(self, reads=False, position=False, velocity=False, velocity_timeout=False, watchdog=False) -> None:
        self.lib.standin_set_failures(int(reads), int(position), int(velocity), int(velocity_timeout), int(watchdog))

    def set_calibration(self, calibrated: bool, auto_init_fails: bool = False) -> None:
        self.lib.standin_set_calibration(int(calibrated), int(auto_init_fails))

    def set_brake(self, on: bool, cause: int = FORCEOFF_VELOCITY) -> None:
        self.lib.standin_set_brake(int(on), cause)

    def force_off(self, cause: int = FORCEOFF_BUTTON) -> None:
        self.lib.standin_force_off(cause)

    def forces(self) -> list[tuple[float, list[float]]]:
        """Every force command so far: (arrival time [s], [fx fy fz tx ty tz] in D)."""
        out, record = [], (ctypes.c_double * 7)()
        for i in range(self.lib.standin_force_count()):
            if self.lib.standin_force(i, record) == 0:
                out.append((record[0], list(record[1:])))
        return out

    def force_count(self) -> int:
        return int(self.lib.standin_force_count())

    def rendered(self) -> list[float]:
        """What the device would render of the last command (after the SDK's caps, zero with forces off)."""
        out = (ctypes.c_double * 6)()
        self.lib.standin_rendered(out)
        return list(out)

    def settings(self) -> dict[str, float]:
        out = (ctypes.c_double * 12)()
        self.lib.standin_settings(out)
        keys = ("gravity", "max_force", "max_torque", "watchdog", "watchdog_trips", "forces_on", "auto_inits",
                "enable_calls", "open_calls", "close_calls", "status_calls", "calibrated")
        return dict(zip(keys, list(out), strict=True))
