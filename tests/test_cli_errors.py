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
    from hsc.teleop.config import DEFAULT_WATCHDOG_TIMEOUT, MAX_WATCHDOG_TIMEOUT

    with pytest.raises(SystemExit):
        main(["teleop", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"default {DEFAULT_WATCHDOG_TIMEOUT:g}, at most {MAX_WATCHDOG_TIMEOUT:g}" in out


@pytest.mark.parametrize("extra", [["--condition", "XYZ"], ["--timeout", "inf"], ["--timeout", "0"],
                                   ["--params", "missing.toml"]])
def test_trial_argument_errors_leave_no_folder(capsys, tmp_path: Path, extra: list[str]) -> None:
    one_line_error(capsys, ["trial", "--out", str(tmp_path / "t"), *extra])
    assert list(tmp_path.iterdir()) == []


def test_trial_out_must_be_a_writable_folder(capsys, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert "not a folder" in one_line_error(capsys, ["trial", "--out", str(blocker), "--timeout", "0.05"])
    assert "file is a file, not a folder" in one_line_error(capsys, ["trial", "--out", str(blocker / "sub"),
                                                                 "--timeout", "0.05"])
    assert blocker.read_text() == "x"


def test_a_failed_rerun_leaves_the_previous_outputs_whole(capsys, tmp_path: Path, monkeypatch) -> None:
    import hsc.trial

    out = tmp_path / "t"
    assert main(["trial", "--out", str(out), "--timeout", "0.05"]) == 1  # timed out (exit 1), outputs written
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "metrics.json" in before

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(hsc.trial, "run_trial", broken)
    assert "No space left" in one_line_error(capsys, ["trial", "--out", str(out), "--timeout", "0.05", "--seed", "1"])
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # not a new series beside old metrics
    assert [p.name for p in tmp_path.iterdir()] == ["t"]  # no temporary folder left
    monkeypatch.undo()
    assert main(["trial", "--out", str(out), "--timeout", "0.05", "--seed", "1"]) == 1  # a complete rerun replaces it
    assert [p.name for p in tmp_path.iterdir()] == ["t"]
    assert json_seed(out) == 1


def json_seed(out: Path) -> int:
    import json

    return int(json.loads((out / "metrics.json").read_text())["seed"])
