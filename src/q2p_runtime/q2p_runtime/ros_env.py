"""The environment every q2p process runs in: DDS on this host only, a ROS_DOMAIN_ID of the run's own.

No ROS import. Tests and the launcher both take a domain from `DomainLease`, which holds an
exclusive lock file per id so that parallel runs on one machine never share a domain.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

# Fast DDS maps domain ids to UDP ports; 0..101 stay clear of the ephemeral port range on Linux.
DOMAIN_ID_RANGE = range(1, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / "q2p-ros-domains"
# Fast DDS's settings for q2p processes (the file says why); read once, when a process creates its
# first participant, so it is set in the environment before that.
FASTDDS_PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
# Threads whose class the profile sets (ordinary, whatever the node's): a launcher that raises a
# node's class leaves them as they are. Fast DDS names its threads; these are the builtin writers'.
DDS_ORDINARY_THREAD_PREFIXES = ("dds.asyn.",)


def use_q2p_fastdds_profile(environ=None) -> None:
    """Points `environ` (default os.environ) at q2p's Fast DDS profile unless it names one."""
    environ = os.environ if environ is None else environ
    environ.setdefault(FASTDDS_PROFILE_ENV, str(FASTDDS_PROFILE))


def localhost_ros_env(domain_id: int, base: dict | None = None) -> dict:
    """A copy of `base` (default os.environ) with discovery on loopback and the given domain."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    use_q2p_fastdds_profile(env)
    # Unbuffered output so a supervisor sees a dying node's last lines.
    env["PYTHONUNBUFFERED"] = "1"
    return env


class DomainLease:
    """An exclusive ROS_DOMAIN_ID for this process's lifetime (or until `release()`)."""

    def __init__(self, preferred: int | None = None):
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        start = preferred if preferred is not None else os.getpid()
        ids = list(DOMAIN_ID_RANGE)
        offset = start % len(ids)
        for domain_id in ids[offset:] + ids[:offset]:
            handle = open(LOCK_DIR / f"{domain_id}.lock", "w")
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id = domain_id
            self._handle = handle
            return
        raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_ID_RANGE} (locks in {LOCK_DIR})")

    def env(self, base: dict | None = None) -> dict:
        return localhost_ros_env(self.domain_id, base)

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
