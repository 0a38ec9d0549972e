"""The MCAP bag: bytes stored as they are, metadata rosbag2 reads, and what survives a crash."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from q2p_bringup import bag
from q2p_msgs_py import contract, convert


def _odom_bytes(t_ns: int, north_m: float) -> bytes:
    from rclpy.serialization import serialize_message

    x = np.zeros(12)
    x[0] = north_m
    return serialize_message(convert.odometry_from_state_ned(x, t_ns))


def test_round_trip_keeps_bytes_and_fields(tmp_path):
    writer = bag.BagWriter(tmp_path / "bag")
    raws = [_odom_bytes(k * 20_000_000, 0.5 * k) for k in range(50)]
    for k, raw in enumerate(raws):
        writer.write(contract.PLATFORM_ODOM.name, 1_000 + k, raw)
    writer.close()
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "bag") as reader:
        stored = [bytes(raw) for _, _, raw in reader.messages()]
    assert stored == raws  # unchanged, byte for byte
    msgs = bag.read_bag(tmp_path / "bag")[contract.PLATFORM_ODOM.name]
    states = [convert.state_ned_from_odometry(m.msg) for m in msgs]
    assert [s[1] for s in states] == [k * 20_000_000 for k in range(50)]
    assert [s[0][0] for s in states] == pytest.approx([0.5 * k for k in range(50)])
    assert [m.log_time_ns for m in msgs] == [1_000 + k for k in range(50)]


def test_metadata_lists_every_contract_topic_with_type_and_hash(tmp_path):
    writer = bag.BagWriter(tmp_path / "bag")
    writer.write(contract.PLATFORM_ODOM.name, 5, _odom_bytes(0, 0.0))
    writer.close()
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["relative_file_paths"] == ["bag.mcap"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == {t.name for t in contract.ALL_TOPICS}
    for t in contract.ALL_TOPICS:
        meta = topics[t.name]["topic_metadata"]
        assert meta["type"] == t.type_name and meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        qos = meta["offered_qos_profiles"][0]
        assert qos["durability"] == ("transient_local" if t.qos.transient_local else "volatile")
    assert topics[contract.PLATFORM_ODOM.name]["message_count"] == 1
    meta_odom = topics[contract.PLATFORM_ODOM.name]["topic_metadata"]
    # The known RIHS01 of nav_msgs/Odometry in Jazzy (as rclpy advertises it).
    assert topics[contract.PLATFORM_ODOM.name]["topic_metadata"]["type_description_hash"] == (
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
    )
    # The MCAP itself: the rosbag2 layout, which rosbags' rosbag2 reader (an independent one) reads.
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    with open(tmp_path / "bag" / "bag.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    channels = {c.topic: c for c in summary.channels.values()}
    odom = channels[contract.PLATFORM_ODOM.name]
    assert odom.message_encoding == "cdr"
    assert odom.metadata["topic_type_hash"] == meta_odom["type_description_hash"]
    assert yaml.safe_load(odom.metadata["offered_qos_profiles"]) == meta_odom["offered_qos_profiles"]
    assert summary.statistics.channel_message_counts == {odom.id: 1}
    assert "serialized_metadata" in metadata["rosbag2"]
    with Reader(tmp_path / "bag") as rosbag2:
        assert {c.topic: (c.msgtype, c.digest) for c in rosbag2.connections} == {
            t.name: (t.type_name, topics[t.name]["topic_metadata"]["type_description_hash"])
            for t in contract.ALL_TOPICS
        }


def test_a_crash_loses_only_what_came_after_the_last_flush(tmp_path):
    # A separate process writes, flushes, writes more and dies without closing; it runs in tmp_path,
    # so `python -c` finds the helper module there.
    script = textwrap.dedent(
        f"""
        import os
        from q2p_bringup import bag
        from test_helper_odom import odom
        w = bag.BagWriter({str(tmp_path / "bag")!r})
        for k in range(300):
            w.write("/q2p/platform/odom", 10 + k, odom(k))
        w.flush()
        for k in range(300, 400):
            w.write("/q2p/platform/odom", 10 + k, odom(k))
        os._exit(9)
        """
    )
    (tmp_path / "test_helper_odom.py").write_text(
        "import numpy as np\n"
        "from rclpy.serialization import serialize_message\n"
        "from q2p_msgs_py import convert\n"
        "def odom(k):\n"
        "    x = np.zeros(12); x[0] = k\n"
        "    return serialize_message(convert.odometry_from_state_ned(x, k * 20_000_000))\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 9, proc.stderr
    msgs = bag.read_bag(tmp_path / "bag")[contract.PLATFORM_ODOM.name]
    assert len(msgs) == 300
    assert convert.state_ned_from_odometry(msgs[-1].msg)[0][0] == 299.0
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 300


def test_large_runs_span_many_chunks_and_stay_readable_between_flushes(tmp_path):
    writer = bag.BagWriter(tmp_path / "bag")
    payload = _odom_bytes(0, 1.0)
    n = 4000  # > 1 MiB of odometry: the writer ends full chunks on its own
    for k in range(n):
        writer.write(contract.TARGET_ODOM.name, k, payload)
    counts_before_close = len(bag.read_bag(tmp_path / "bag").get(contract.TARGET_ODOM.name, []))
    assert 0 < counts_before_close < n  # the full chunks, without the pending one
    writer.flush()
    assert len(bag.read_bag(tmp_path / "bag")[contract.TARGET_ODOM.name]) == n
    writer.close()
    assert bag.bag_topic_counts(tmp_path / "bag")[contract.TARGET_ODOM.name] == n
    from mcap.reader import make_reader

    with open(tmp_path / "bag" / "bag.mcap", "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) >= 3


def test_a_file_cut_anywhere_reads_as_a_prefix(tmp_path):
    # What a crash in the middle of writing a chunk leaves: the whole chunks before it.
    writer = bag.BagWriter(tmp_path / "bag")
    for k in range(40):
        writer.write(contract.PLATFORM_ODOM.name, k, _odom_bytes(k, float(k)))
        if k % 10 == 9:
            writer.flush()
    writer.close()
    mcap_file = tmp_path / "bag" / "bag.mcap"
    whole = mcap_file.read_bytes()
    seen = set()
    for cut in range(0, len(whole), 251):
        mcap_file.write_bytes(whole[:cut])
        got = bag.read_bag(tmp_path / "bag").get(contract.PLATFORM_ODOM.name, []) if cut >= 8 else []
        norths = [convert.state_ned_from_odometry(m.msg)[0][0] for m in got]
        assert norths == [float(k) for k in range(len(norths))]
        assert len(norths) % 10 == 0  # whole flushed chunks only
        seen.add(len(norths))
    assert seen == {0, 10, 20, 30, 40}
