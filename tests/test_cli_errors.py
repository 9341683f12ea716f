"""User errors on the command line: one line on stderr, exit code 2, no traceback, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsc.cli import main


def one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run ``hsc argv``; assert exit code 2 and a single-line error without a traceback."""
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("value", ["inf", "nan", "-1"])
def test_study_timeout_must_be_finite(capsys, tmp_path: Path, value: str) -> None:
    line = one_line_error(capsys, ["study", "--subjects", "1", "--out", str(tmp_path / "s"), "--timeout", value,
                                   "--no-progress"])
    assert "timeout" in line
    assert not (tmp_path / "s").exists()
