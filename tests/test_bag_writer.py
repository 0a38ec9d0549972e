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
    # The known RIHS01 of nav_msgs/Odometry in Jazzy (as rclpy advertises it).
    assert topics[contract.PLATFORM_ODOM.name]["topic_metadata"]["type_description_hash"] == (
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
    )
    assert (tmp_path / "bag" / "bag.mcap").read_bytes()[-8:] == bag.MCAP_MAGIC


def test_a_crash_loses_only_what_came_after_the_last_flush(tmp_path):
    # A separate process writes, flushes, writes more and dies without closing.
    script = textwrap.dedent(
        f"""
        import os, sys
        sys.path.insert(0, {str(tmp_path)!r})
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
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 9, proc.stderr
    msgs = bag.read_bag(tmp_path / "bag")[contract.PLATFORM_ODOM.name]
    assert len(msgs) == 300
    assert convert.state_ned_from_odometry(msgs[-1].msg)[0][0] == 299.0
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 300


def test_large_runs_span_many_chunks_and_stay_readable_between_flushes(tmp_path):
    writer = bag.BagWriter(tmp_path / "bag")
    payload = _odom_bytes(0, 1.0)
    n = 4000  # > 1 MiB of odometry: rosbags closes chunks on its own, each one readable
    for k in range(n):
        writer.write(contract.TARGET_ODOM.name, k, payload)
    assert len(writer._writer.storage.chunks) >= 1
    counts_before_close = len(bag.read_bag(tmp_path / "bag").get(contract.TARGET_ODOM.name, []))
    assert 0 < counts_before_close <= n
    writer.close()
    assert bag.bag_topic_counts(tmp_path / "bag")[contract.TARGET_ODOM.name] == n
