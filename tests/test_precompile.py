"""`hsc compile` (hsc.precompile) warms every compiled kernel into the disk cache.

In a fresh process with an empty cache, ``compile_all`` must compile every Numba function of
every module that uses Numba (found by reading the sources, so a new kernel file is checked
too), and leave a cache index for each one: a kernel it misses would compile in the first
trial or robot session instead. Slow (a cold compile of everything, about a minute per core).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import hsc

pytest.importorskip("mujoco")  # the simulation's kernels are warmed with the [sim] extra only

SOURCE = Path(hsc.__file__).parent

COLD_COMPILE = """
import importlib, json, sys
from numba.core.registry import CPUDispatcher
from hsc.precompile import compile_all

modules = [importlib.import_module(name) for name in sys.argv[1:]]
compile_all()
print(json.dumps({m.__name__: {k: len(v.signatures) for k, v in vars(m).items()
                              if isinstance(v, CPUDispatcher) and v.__module__ == m.__name__}
                  for m in modules}))
"""


def numba_modules() -> dict[str, Path]:
    """Every module of the package whose source uses Numba, by import name."""
    found = {}
    for path in sorted(SOURCE.rglob("*.py")):
        if "from numba import" in path.read_text(encoding="utf-8"):
            found["hsc." + ".".join(path.relative_to(SOURCE).with_suffix("").parts)] = path
    return found


def test_compile_all_warms_every_kernel(tmp_path: Path) -> None:
    modules = numba_modules()
    assert {"hsc._cost_kernels", "hsc._arm_kernels", "hsc.control._operator_arm_kernels"} <= modules.keys()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env["PYTHONPATH"] = os.pathsep.join([str(SOURCE.parent), *filter(None, [env.get("PYTHONPATH")])])
    out = subprocess.run([sys.executable, "-c", COLD_COMPILE, *modules], env=env, capture_output=True,
                         text=True, timeout=1200)
    assert out.returncode == 0, out.stderr[-3000:]
    compiled = json.loads(out.stdout.strip().splitlines()[-1])
    kernels = [(module, name) for module, functions in compiled.items() for name in functions]
    assert len(kernels) >= 40  # every module's functions were found (no silent empty list)
    missed = [f"{module}.{name}" for module, functions in compiled.items() for name, n in functions.items()
              if n == 0]
    assert not missed, f"hsc compile does not compile {missed}"
    index = {p.name for p in tmp_path.rglob("*.nbi")}
    uncached = [f"{module}.{name}" for module, name in kernels
                if not any(i.startswith(f"{module.rsplit('.', 1)[1]}.{name}-") for i in index)]
    assert not uncached, f"compiled but not in the disk cache: {uncached}"
