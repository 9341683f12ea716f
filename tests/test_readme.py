"""The README's Python block runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_block_runs_as_written(capsys):
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1, "the README has one Python block"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - the README's own code
    command = namespace["command"]
    assert np.all(np.isfinite(command.qdot_a)) and command.qdot_a.shape == (6,)
    assert namespace["mine"].arm_a.dof == 6
    assert "collision_ab" in capsys.readouterr().out
