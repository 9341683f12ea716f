"""User errors on the command line: one line on stderr, exit code 2, no traceback, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsc.cli import main


def one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run ``hsc argv``; assert exit code 2 and a single-line error without a traceback."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: its usage line, then the one error line
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith(("usage:", " "))]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("value", ["inf", "nan", "-1"])
def test_study_timeout_must_be_finite(capsys, tmp_path: Path, value: str) -> None:
    line = one_line_error(capsys, ["study", "--subjects", "1", "--out", str(tmp_path / "s"), "--timeout", value,
                                   "--no-progress"])
    assert "timeout" in line
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("port", ["70000", "-1", "0", "http"])
def test_teleop_port_out_of_range(capsys, port: str) -> None:
    assert "--port" in one_line_error(capsys, ["teleop", "--port", port, "--duration", "0.1"])


@pytest.mark.parametrize("value", ["1e9", "0", "nan", "inf"])
def test_teleop_watchdog_timeout_is_bounded(capsys, value: str) -> None:
    pytest.importorskip("viser")
    assert "watchdog_timeout" in one_line_error(capsys, ["teleop", "--watchdog-timeout", value, "--duration", "0.1"])


def test_teleop_watchdog_help_names_the_real_default(capsys) -> None:
    from hsc.teleop.session import DEFAULT_WATCHDOG_TIMEOUT, MAX_WATCHDOG_TIMEOUT

    with pytest.raises(SystemExit):
        main(["teleop", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"default {DEFAULT_WATCHDOG_TIMEOUT:g}, at most {MAX_WATCHDOG_TIMEOUT:g}" in out
