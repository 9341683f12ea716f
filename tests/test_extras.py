"""The core runs without any extra, and each optional part names its extra when it is missing."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from hsc.extras import EXTRAS, MissingExtra, missing_modules, require

# a meta-path finder that makes the given top-level modules unimportable, as on a core-only install
_BLOCKER = """
import importlib.abc, sys
BLOCKED = set({blocked!r})
class _Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _Blocker())
import importlib.util
_find = importlib.util.find_spec
def _find_spec(name, package=None):
    if name.split(".")[0] in BLOCKED:
        return None
    return _find(name, package)
importlib.util.find_spec = _find_spec
"""

ALL_OPTIONAL = sorted({m for modules in EXTRAS.values() for m in modules} | {"imageio", "pandas"})


def _run(code: str, blocked: list[str]) -> subprocess.CompletedProcess:
    script = _BLOCKER.format(blocked=blocked) + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)


def test_the_core_steps_the_controller_without_any_extra():
    out = _run("""
        import numpy as np, hsc
        system = hsc.paper_system()
        controller = hsc.SharedController(system, hsc.Condition.parse("SHR"))
        q_a, q_b = system.configuration("home")
        objects = system.layout.objects
        command = controller.step(hsc.Observation(q_a, q_b, objects["cube"].position,
                                                  objects["parallelepiped"].position), np.zeros(6))
        assert np.all(np.isfinite(command.qdot_a))
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
        assert not loaded, loaded
        print("core ok")
    """, ALL_OPTIONAL)
    assert out.returncode == 0, out.stderr
    assert "core ok" in out.stdout


@pytest.mark.parametrize(("module", "blocked", "extra"), [
    ("hsc.sim", ["mujoco"], "sim"),
    ("hsc.trial", ["mujoco"], "sim"),
    ("hsc.study", ["statsmodels"], "study"),
    ("hsc.teleop", ["viser"], "teleop"),
])
def test_an_optional_part_names_its_extra(module, blocked, extra):
    out = _run(f"""
        import importlib
        from hsc.extras import MissingExtra
        try:
            importlib.import_module({module!r})
        except MissingExtra as exc:
            print("MISSING:", exc)
    """, blocked)
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip()
    assert line.startswith("MISSING:") and "\n" not in line
    assert f"pip install 'haptic-shared-control[{extra}]'" in line and blocked[0] in line


def test_the_cli_reports_a_missing_extra_in_one_line():
    out = _run("""
        from hsc.cli import main
        raise SystemExit(main(["trial", "--condition", "SHR", "--out", "/nonexistent-never-written"]))
    """, ["mujoco"])
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "haptic-shared-control[sim]" in out.stderr


def test_require_checks_what_is_installed():
    assert missing_modules("sim") == []
    with pytest.raises(ValueError, match="unknown extra"):
        require("simulation", "x")
    assert issubclass(MissingExtra, ImportError)
