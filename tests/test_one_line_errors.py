"""Finding 6 of the robustness issue, one case at a time: each user error is one line on stderr with
exit code 2 and no traceback (output folders, unreadable TOML, damaged study databases, a full
disk, concurrent imports), and library calls with non-numbers raise an hsc error naming the field."""

from __future__ import annotations

import errno
import os
import shutil
import sqlite3
import threading
from pathlib import Path

import numpy as np
import pytest

import hsc
from hsc.cli import main
from hsc.study import import_csv
from hsc.study.store import DB_FILE, StudyDatabaseDamaged, StudyStore
from hsc.trial import STUDY_PARAMS
from tests.test_cli_errors import one_line_error
from tests.test_study_import import good_rows, write_csv

SYNTHETIC = ["--trial-fn", "hsc.study.synthetic:synthetic_trial", "--executor", "serial", "--no-progress"]
ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("study") / "st"
    assert main(["study", "--subjects", "4", "--out", str(folder), *SYNTHETIC]) == 0
    return folder


@pytest.fixture(scope="module")
def real_csv(tmp_path_factory) -> Path:
    return write_csv(tmp_path_factory.mktemp("csv") / "real.csv", good_rows(("P01",)))


def _commands(study: Path, real_csv: Path, out: Path) -> dict[str, list[str]]:
    return {"study": ["study", "--subjects", "1", "--out", str(out), *SYNTHETIC],
            "study import": ["study", "import", str(out), str(real_csv)],
            "analyze": ["analyze", str(study), "--out", str(out)],
            "export": ["export", str(study), "--out", str(out)]}


def _unwritable(folder: Path, monkeypatch) -> None:
    """A folder without write permission; as root (who writes anyway) the write check meets the
    EACCES a normal user's write would get."""
    folder.mkdir()
    folder.chmod(0o500)
    if os.geteuid() == 0:
        def refused(*args, **kwargs):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        monkeypatch.setattr("hsc.outputs.tempfile.mkstemp", refused)


@pytest.mark.parametrize("command", ["study", "study import", "analyze", "export"])
@pytest.mark.parametrize("kind", ["a file", "under a file", "unwritable"])
def test_bad_out_folders(study, real_csv, tmp_path, capsys, monkeypatch, command, kind) -> None:
    if kind == "a file":
        out = tmp_path / "taken"
        out.write_text("not a folder")
        expected = "is a file, not a folder"
    elif kind == "under a file":  # unreachable: its parent is a file
        (tmp_path / "taken").write_text("not a folder")
        out = tmp_path / "taken" / "sub" / "out"
        expected = "is a file, not a folder"
    else:
        _unwritable(tmp_path / "locked", monkeypatch)
        out = tmp_path / "locked" / "out"
        expected = "Permission denied"
    try:
        line = one_line_error(capsys, _commands(study, real_csv, out)[command])
    finally:
        if (tmp_path / "locked").exists():
            (tmp_path / "locked").chmod(0o700)
    assert expected in line and str(out) in line
    assert not out.is_dir()  # nothing made


@pytest.mark.parametrize("what", ["--params", "--layout"])
@pytest.mark.parametrize(("content", "expected"), [
    (b"[control]\nk_M = 1.0 # caf\xe9 in Latin-1\n", "not UTF-8"),
    (b"x = " + b"1" * 400 + b"\n", "outside the 64-bit range (400 digits)"),
    (b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested too deeply"),
    (b"x = " + b"[" * 100 + b"]" * 100 + b"\n", "nested more than 64 levels"),
])
def test_unreadable_toml_files(tmp_path, capsys, what, content, expected) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    line = one_line_error(capsys, ["cost", what, str(path)])
    assert expected in line and str(path) in line
    assert ("parameter file" if what == "--params" else "layout") in line


def test_trial_params_not_utf8(tmp_path, capsys) -> None:
    path = tmp_path / "p.toml"
    path.write_bytes(b"[cost.collision]\nrho = 0.01 \xff\n")
    assert "not UTF-8" in one_line_error(capsys, ["trial", "--params", str(path), "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists()


def _copy(study: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "copy"
    shutil.copytree(study, folder)
    (folder / "study.lock").unlink(missing_ok=True)
    return folder


def test_corrupted_late_pages(study, tmp_path, capsys) -> None:
    folder = _copy(study, tmp_path)
    db = folder / DB_FILE
    size = db.stat().st_size
    assert size >= 8 * 4096  # the first pages (the schema, the study row) stay intact
    with open(db, "r+b") as f:
        f.seek(size - 3 * 4096)
        f.write(np.random.default_rng(0).bytes(3 * 4096))
    with pytest.raises(StudyDatabaseDamaged, match="is damaged"):
        StudyStore.open(folder, readonly=True)
    for argv in (["analyze", str(folder), "--out", str(tmp_path / "rep")],
                 ["export", str(folder), "--out", str(tmp_path / "exp")],
                 ["study", "--subjects", "4", "--out", str(folder), *SYNTHETIC]):
        line = one_line_error(capsys, argv)
        assert "study database" in line and "is damaged" in line and "restore it from a copy" in line


@pytest.mark.parametrize(("sql", "metric"), [
    ("UPDATE metrics SET value = 'abc' WHERE type = 'float'", "of type float holds 'abc'"),
    ("UPDATE metrics SET value = 'x' WHERE type = 'int'", "of type int holds 'x'"),
    ("UPDATE metrics SET value = 7 WHERE type = 'bool'", "of type bool holds 7"),
])
def test_wrong_metric_types(study, tmp_path, capsys, sql, metric) -> None:
    folder = _copy(study, tmp_path)
    conn = sqlite3.connect(folder / DB_FILE)
    assert conn.execute(sql).rowcount > 0
    conn.commit()
    conn.close()
    with StudyStore.open(folder, readonly=True) as store, pytest.raises(StudyDatabaseDamaged, match=metric):
        store.trials()
    for argv in (["analyze", str(folder), "--out", str(tmp_path / "rep")],
                 ["export", str(folder), "--out", str(tmp_path / "exp")]):
        line = one_line_error(capsys, argv)
        assert "is damaged" in line and metric in line


def _full_disk(*args, **kwargs):
    raise ENOSPC


def test_disk_full_in_a_trial(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setattr("hsc.trial_io.write_metrics", _full_disk)
    line = one_line_error(capsys, ["trial", "--timeout", "0.05", "--out", str(tmp_path / "t")])
    assert "No space left on device" in line
    assert not (tmp_path / "t").exists() and not list(tmp_path.glob(".t.*"))


def test_disk_full_in_a_study_then_resume(tmp_path, capsys, monkeypatch) -> None:
    folder = tmp_path / "st"
    monkeypatch.setattr("hsc.trial_io.atomic_write_bytes", _full_disk)
    line = one_line_error(capsys, ["study", "--subjects", "1", "--out", str(folder), *SYNTHETIC])
    assert "No space left on device" in line and "run the same command again" in line
    monkeypatch.undo()  # space freed: the rerun finishes the study
    assert main(["study", "--subjects", "1", "--out", str(folder), *SYNTHETIC]) == 0
    with StudyStore.open(folder, readonly=True) as store:
        assert store.counts()["done"] == 8


def test_disk_full_in_analyze(study, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setattr("hsc.study.report._atomic_text", _full_disk)
    line = one_line_error(capsys, ["analyze", str(study), "--out", str(tmp_path / "rep")])
    assert line.startswith("hsc analyze: error:") and "No space left on device" in line


def test_concurrent_imports_into_one_folder(tmp_path) -> None:
    """Four imports at once into one new folder: every trial stored once, subjects numbered apart;
    the same subject imported twice at once is refused for one of the two, with the CSV error."""
    folder = tmp_path / "real"
    paths = [write_csv(tmp_path / f"p{k}.csv", good_rows((f"P{k:02d}",), seed=k)) for k in range(4)]
    paths.append(write_csv(tmp_path / "again.csv", good_rows(("P00",), seed=9)))
    barrier = threading.Barrier(len(paths))
    outcomes: dict[str, object] = {}

    def one(path: Path) -> None:
        barrier.wait()
        try:
            outcomes[path.name] = import_csv(folder, path)
        except hsc.HscError as exc:
            outcomes[path.name] = exc

    threads = [threading.Thread(target=one, args=(p,)) for p in paths]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    refused = [name for name, v in outcomes.items() if isinstance(v, hsc.HscError)]
    assert sorted(refused) in (["again.csv"], ["p0.csv"]), outcomes
    assert "already has condition" in str(outcomes[refused[0]])
    with StudyStore.open(folder, readonly=True) as store:
        trials = store.trials()
        assert len(trials) == 32 and len({(t["subject"], t["condition"]) for t in trials}) == 32
        assert sorted(s["label"] for s in store.subjects()) == ["P00", "P01", "P02", "P03"]


# ---------------------------------------------------------------- library calls with non-numbers
@pytest.fixture(scope="module")
def study_system():
    return hsc.paper_system(STUDY_PARAMS)


@pytest.mark.parametrize("q", [["a"] * 6, "abcdef", {"a": 1}, [None] * 6])
def test_check_q_names_the_configuration(study_system, q) -> None:
    with pytest.raises(hsc.InvalidConfiguration, match="q of arm 'A' (must be 6 numbers|has non-finite entries)"):
        study_system.arm_a.check_q(q)


def test_controller_step_with_strings_names_the_field(study_system) -> None:
    from hsc.vision import Feature

    controller = hsc.SharedController(study_system, hsc.Condition.parse("SHR"))
    q_a, q_b = study_system.configuration("pregrasp")
    cube, box = (study_system.layout.objects[k].position for k in ("cube", "parallelepiped"))
    cases = [(hsc.Observation(["a"] * 6, q_b, cube, box), np.zeros(6), "q of arm 'A'"),
             (hsc.Observation(q_a, "b" * 6, cube, box), np.zeros(6), "q of arm 'B'"),
             (hsc.Observation(q_a, q_b, "abc", box), np.zeros(6), "observation.object_a"),
             (hsc.Observation(q_a, q_b, cube, ["x", "y", "z"]), np.zeros(6), "observation.target_b"),
             (hsc.Observation(q_a, q_b, cube, None, feature_b=Feature("a", 0.0, 1.0)), np.zeros(6),
              "observation.feature_b.x"),
             (hsc.Observation(q_a, q_b, cube, box), "abcdef", "master_twist")]
    for obs, u_m, field in cases:
        with pytest.raises(hsc.InvalidConfiguration, match=field):
            controller.step(obs, u_m)


def test_parameter_dataclasses_with_a_string_name_the_field() -> None:
    with pytest.raises(hsc.InvalidParameter, match="ControlParams.k_A must be a number"):
        hsc.ControlParams(k_A="2.0")  # type: ignore[arg-type]
    with pytest.raises(hsc.InvalidParameter, match="CollisionParams.alpha must be a number"):
        hsc.CollisionParams(alpha="20")  # type: ignore[arg-type]
    with pytest.raises(hsc.InvalidParameter, match=r"params.control.k_M must be a number"):
        hsc.SystemParams().with_overrides({"control.k_M": "fast"})
