"""q2p_runtime.ros_env: the environment every q2p process gets (loopback discovery, a domain of the
run's own, q2p's Fast DDS profile unless the user names one)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from q2p_runtime.ros_env import FASTDDS_PROFILE, FASTDDS_PROFILE_ENV, DomainLease, localhost_ros_env


def test_the_env_is_loopback_in_its_domain_with_the_q2p_profile():
    env = localhost_ros_env(42, base={"ROS_STATIC_PEERS": "127.0.0.1"})
    assert env["ROS_DOMAIN_ID"] == "42" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in env
    assert env[FASTDDS_PROFILE_ENV] == str(FASTDDS_PROFILE)


def test_the_profile_keeps_discovery_off_the_intra_process_path():
    root = ET.parse(FASTDDS_PROFILE).getroot()
    (setting,) = [e for e in root.iter() if e.tag.endswith("intraprocess_delivery")]
    assert setting.text == "USER_DATA_ONLY"


def test_a_users_own_profile_is_kept():
    env = localhost_ros_env(7, base={FASTDDS_PROFILE_ENV: "/etc/my_fastdds.xml"})
    assert env[FASTDDS_PROFILE_ENV] == "/etc/my_fastdds.xml"


def test_two_leases_never_share_a_domain():
    with DomainLease(preferred=5) as first, DomainLease(preferred=5) as second:
        assert first.domain_id != second.domain_id
