"""A trial's MCAP log: standard ROS 2 messages, read back by rosbags and by the MCAP reference reader."""

from __future__ import annotations

import numpy as np
import pytest

from hsc.errors import HscError
from hsc.mcap_log import read_custom_metadata, write_mcap
from hsc.trial import run_trial


@pytest.fixture(scope="module")
def trial():
    return run_trial("SHR", subject=0, seed=1, timeout=0.5)


def test_mcap_reads_back_with_rosbags_and_the_mcap_reader(trial, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    meta = trial.file_metadata()
    path = write_mcap(trial.series, tmp_path / "log", meta)
    n = len(trial.series["t"])
    ts = get_typestore(Stores.ROS2_KILTED)
    with Reader(tmp_path / "log") as reader:
        topics = {c.topic: c for c in reader.connections}
        for topic in ("/arm_a/joint_states", "/arm_b/joint_velocity_command", "/master/twist",
                      "/master/wrench_rendered", "/hsc/H", "/hsc/status"):
            assert topics[topic].msgcount == n, topic
        q_a = []
        for conn, _stamp, raw in reader.messages(connections=[topics["/arm_a/joint_states"]]):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            q_a.append(msg.position)
            assert list(msg.name) == meta["joint_names_a"]
        np.testing.assert_array_equal(np.array(q_a), trial.series["q_a"])
    assert read_custom_metadata(tmp_path / "log")["condition"] == "SHR"
    assert path.name == "log.mcap" and sorted(p.name for p in tmp_path.iterdir()) == ["log"]
    # an independent parser of the file (the MCAP project's reader and its ROS 2 CDR decoder)
    wrench, stamps, status = [], [], []
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=["/master/wrench_rendered", "/hsc/status"]):
            if channel.topic == "/master/wrench_rendered":
                wrench.append([decoded.wrench.force.x, decoded.wrench.force.y, decoded.wrench.force.z,
                               decoded.wrench.torque.x, decoded.wrench.torque.y, decoded.wrench.torque.z])
                stamps.append(decoded.header.stamp.sec + 1e-9 * decoded.header.stamp.nanosec)
                assert decoded.header.frame_id == "master" and message.log_time == round(stamps[-1] * 1e9)
            else:
                status.append(decoded)
    np.testing.assert_allclose(np.array(wrench), trial.series["f_m"], rtol=0, atol=0)
    np.testing.assert_allclose(stamps, trial.series["t"], atol=1e-9)
    bits = trial.series["status"]
    assert [s.level for s in status] == [1 if b else 0 for b in bits]
    assert [s.message for s in status] == [str(m) for m in trial.series["mode"]]


def test_mcap_refuses_a_foreign_folder_and_wrong_joint_names(trial, tmp_path):
    other = tmp_path / "data"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(HscError, match="not an MCAP log"):
        write_mcap(trial.series, other, trial.file_metadata())
    assert (other / "notes.txt").read_text() == "mine"
    meta = dict(trial.file_metadata(), joint_names_a=["j1"])
    with pytest.raises(HscError, match="joints"):
        write_mcap(trial.series, tmp_path / "log", meta)
    # a log of its own is replaced
    write_mcap(trial.series, tmp_path / "log2", trial.file_metadata())
    write_mcap(trial.series, tmp_path / "log2", trial.file_metadata())
