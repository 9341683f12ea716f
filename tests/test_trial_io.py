"""Trial outputs: metrics JSON, Parquet round trip, plot, video recorder."""

from __future__ import annotations

import json

import numpy as np

from hsc.trial_io import VideoRecorder, plot_trial, read_series, write_metrics, write_series


def synthetic_series(n: int = 50) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {
        "t": np.arange(n) * 0.01, "q_a": rng.normal(size=(n, 6)), "u_m": rng.normal(size=(n, 6)),
        "f_m": rng.normal(size=(n, 6)), "H": rng.uniform(0, 1, n), "d_min": rng.uniform(0, 0.5, n),
        "speed_b": rng.uniform(0, 0.2, n), "mode": np.array(["far"] * (n // 2) + ["near"] * (n - n // 2)),
        "gripper_closed": np.arange(n) > 40, "collisions": np.cumsum(rng.integers(0, 2, n)),
    }


def test_series_round_trip(tmp_path):
    series = synthetic_series()
    path = write_series(series, tmp_path)
    back = read_series(path)
    assert set(back) == set(series)
    for name, values in series.items():
        if values.dtype.kind in "US":
            assert list(back[name]) == list(values)
        else:
            assert np.array_equal(back[name], values), name
    assert not list(tmp_path.glob("*.part"))


def test_metrics_json_handles_numpy_and_nonfinite(tmp_path):
    path = write_metrics({"success": np.bool_(True), "completion_time": float("nan"), "collisions": np.int64(2)},
                         tmp_path)
    data = json.loads(path.read_text())
    assert data == {"success": True, "completion_time": None, "collisions": 2}


def test_plot_written(tmp_path):
    path = plot_trial(synthetic_series(), tmp_path / "trial.png", title="test")
    assert path.stat().st_size > 10_000 and path.read_bytes()[:4] == b"\x89PNG"


def test_video_recorder_reports_backend(tmp_path):
    recorder = VideoRecorder(fps=10)
    assert isinstance(recorder.available, bool) and recorder.reason
    if not recorder.available:
        assert recorder.save(tmp_path / "v.mp4") is None
        return
    from hsc.sim import Plant

    plant = Plant()
    for _ in range(30):
        state = plant.step(np.array([0.3, 0, 0, 0, 0, 0]), np.zeros(6), False)
        recorder(plant, state.t)
    assert len(recorder.frames) in (3, 4)  # 0.3 s at 10 fps
    path = recorder.save(tmp_path / "v.mp4")
    assert path is not None and path.stat().st_size > 1000


def test_every_column_of_a_real_trial_has_a_unit_and_the_file_names_the_trial(tmp_path):
    import pyarrow.parquet as pq

    from hsc.series_schema import column_info
    from hsc.trial import run_trial
    from hsc.trial_io import read_metadata

    result = run_trial("SHR", subject=1, seed=3, timeout=0.3)
    unknown = [k for k in result.series if column_info(k) is None]
    assert not unknown, f"series keys without a meaning in hsc.series_schema: {unknown}"
    path = write_series(result.series, tmp_path, result.file_metadata())
    schema = pq.read_schema(path)
    meta = read_metadata(path)
    assert (meta["condition"], meta["subject"], meta["seed"]) == ("SHR", 1, 3)
    assert meta["param_hash"] == result.metrics["param_hash"] and meta["version"] == result.metrics["version"]
    assert meta["joint_names_a"] == list(result.joint_names[0]) and len(meta["joint_names_a"]) == 6
    assert meta["control_period"] == 0.01
    field = schema.field("q_a_2")
    assert field.metadata[b"unit"] == b"rad" and field.metadata[b"component"] == meta["joint_names_a"][2].encode()
    assert schema.field("f_m_4").metadata[b"component"] == b"ty"
    for name in ("u_m", "f_cmd", "f_m", "f_h"):  # the handle's twist and wrenches: master frame
        assert all(schema.field(f"{name}_{k}").metadata[b"frame"] == b"M" for k in range(6)), name
    assert schema.field("t").metadata[b"unit"] == b"s"
    assert schema.field("H_collision_ab").metadata[b"unit"] == b"J"
    # the annotations change nothing in the values
    back = read_series(path)
    np.testing.assert_array_equal(back["q_a"], result.series["q_a"])
