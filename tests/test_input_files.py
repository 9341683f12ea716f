"""Every file input is a regular file of bounded size (hsc.file_input): a device, a FIFO, a folder
or an oversized file gets one line naming it, at once (a FIFO without a writer does not hang)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hsc.errors import HscError, LayoutError, ModelError
from hsc.file_input import MAX_MESH_BYTES, MAX_TEXT_BYTES, check_input, read_input
from tests.test_cli_errors import one_line_error

needs_fifo = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
needs_dev = pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    return path


@needs_fifo
def test_a_fifo_is_refused_without_waiting_for_a_writer(fifo: Path) -> None:
    start = time.monotonic()
    with pytest.raises(LayoutError, match=r"cannot read layout .*pipe.toml: not a regular file \(a FIFO\)"):
        read_input(fifo, "layout", LayoutError)
    assert time.monotonic() - start < 1.0


@needs_dev
@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_endless_devices_are_refused(device: str) -> None:
    with pytest.raises(HscError, match="a character device"):
        read_input(device, "layout", HscError)


def test_folders_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(HscError, match="a folder"):
        read_input(tmp_path, "URDF", HscError)
    with pytest.raises(HscError, match="No such file"):
        read_input(tmp_path / "missing.toml", "URDF", HscError)


def test_the_size_limit(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:  # sparse: no disk used
        f.truncate(MAX_TEXT_BYTES + 1)
    with pytest.raises(HscError, match="more than the 4 MB such a file may have"):
        read_input(big, "parameter file", HscError)
    small = tmp_path / "ok.toml"
    small.write_bytes(b"x" * 100)
    assert read_input(small, "parameter file", HscError) == b"x" * 100
    with pytest.raises(HscError, match="more than the 99 bytes"):
        read_input(small, "parameter file", HscError, limit=99)
    with pytest.raises(HscError, match="more than the 99 bytes"):
        check_input(small, "mesh", HscError, limit=99)
    assert check_input(small, "mesh", HscError, limit=100) == small


@needs_dev
@pytest.mark.parametrize("argv", [
    ["cost", "--layout", "/dev/zero"],
    ["cost", "--layout", "/dev/urandom"],
    ["cost", "--params", "/dev/zero"],
    ["spheres", "/dev/zero", "--tool", "tool0"],
    ["trial", "--layout", "/dev/zero", "--out", "{tmp}/t"],
])
def test_cli_devices_get_one_line(capsys, tmp_path: Path, argv: list[str]) -> None:
    line = one_line_error(capsys, [a.format(tmp=tmp_path) for a in argv])
    assert "/dev/" in line and "not a regular file (a character device)" in line, line
    assert "not found" not in line


@needs_fifo
def test_cli_fifo_layout_does_not_hang(fifo: Path) -> None:
    """In a child process, as a hang would block the suite: exit 2 within the timeout."""
    out = subprocess.run([sys.executable, "-m", "hsc.cli", "cost", "--layout", str(fifo)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "a FIFO" in out.stderr and "Traceback" not in out.stderr, out.stderr


def _layout_with(tmp_path: Path, **arm_a: str) -> Path:
    from hsc.layout import PAPER_LAYOUT
    from hsc.robots import ROBOTS_DIR

    text = PAPER_LAYOUT.read_text()
    for key, value in arm_a.items():
        text = text.replace(f'{key} = "viper850', f'{key} = "{value}" # ', 1)
    path = tmp_path / "cell.toml"
    path.write_text(text.replace('"viper650', f'"{ROBOTS_DIR}/viper650'))
    return path


@needs_fifo
def test_a_layouts_urdf_is_read_through_the_check(tmp_path: Path, fifo: Path) -> None:
    from hsc.layout import load_layout
    from hsc.system import system_from_layout

    layout = load_layout(_layout_with(tmp_path, urdf=str(fifo)))
    with pytest.raises(ModelError, match="a FIFO"):
        system_from_layout(layout)
    with pytest.raises(ModelError, match="a FIFO"):
        system_from_layout(load_layout(_layout_with(tmp_path, spheres=str(fifo))))


def test_a_mesh_above_its_limit_is_refused(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    from hsc.urdf_model import UrdfModel

    mesh = tmp_path / "huge.stl"
    with open(mesh, "wb") as f:
        f.truncate(MAX_MESH_BYTES + 1)
    urdf = tmp_path / "arm.urdf"
    urdf.write_text('<robot name="r"><link name="base"/><link name="l1"><collision><geometry>'
                    '<mesh filename="huge.stl"/></geometry></collision></link>'
                    '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
                    '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>')
    with pytest.raises(ModelError, match=r"mesh file .*huge.stl: 67108865 bytes, more than the 64 MB"):
        UrdfModel.load(urdf).link_shapes()


def test_a_file_where_a_folder_is_needed_is_named(capsys, tmp_path: Path) -> None:
    """mkdir's "File exists" said little: the line names the file in the way."""
    (tmp_path / "FILE").write_text("x")
    line = one_line_error(capsys, ["trial", "--out", str(tmp_path / "FILE" / "t")])
    assert "FILE is a file, not a folder" in line and "File exists" not in line


def test_any_file_exists_error_gets_a_clear_line(capsys, monkeypatch, tmp_path: Path) -> None:
    import hsc.cli.report as report_cli

    def in_the_way(args: object) -> int:
        (tmp_path / "out").write_text("x")
        (tmp_path / "out").mkdir()
        return 0

    monkeypatch.setattr(report_cli, "run_analyze", in_the_way)
    line = one_line_error(capsys, ["analyze", str(tmp_path)])
    assert line.endswith("out: a file is there, where a folder is needed"), line
