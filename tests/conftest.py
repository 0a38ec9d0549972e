"""Every test run gets its own ROS_DOMAIN_ID and localhost-only discovery, for the test process and
every process it starts (they inherit os.environ, set once here, or take `ros_env` explicitly)."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest
from q2p_runtime.ros_env import DomainLease, localhost_ros_env

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = REPO / "data"  # shipped with the repository (data/README.md)
ALFA_DIR = DATA_DIR / "alfa-carbonz-2018-07-18-15-53-31"

# Set before any test imports rclpy: the whole session is on loopback in a domain of its own.
_SESSION_LEASE = DomainLease()
os.environ.update(localhost_ros_env(_SESSION_LEASE.domain_id))
# No background builds of IPOPT's compiled NLP (66 s of gcc each, one per problem the tests rescue
# on): the interpreted NLP gives the same numbers; tests/test_mpc_codegen.py turns it on for its own.
os.environ["Q2P_BACKGROUND_NLP_BUILD"] = "0"


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    return _SESSION_LEASE.domain_id


_LEASES_TAKEN = itertools.count(1)


@pytest.fixture
def ros_env():
    """A fresh domain for one test that starts processes, so a straggler of an earlier test can
    never talk to it: each test starts its search one id further on, so the id the last test
    released is the last one reused. Yields the environment to pass to subprocesses (and its
    ROS_DOMAIN_ID to the test's own rclpy contexts: ros_harness.Probe(env=...)); os.environ is left
    as it is."""
    with DomainLease(preferred=os.getpid() + next(_LEASES_TAKEN)) as lease:
        yield lease.env()


@pytest.fixture(scope="session")
def alfa_dir() -> Path:
    if not ALFA_DIR.is_dir():
        raise FileNotFoundError(f"the ALFA flight is expected in {ALFA_DIR} (the repository's data/)")
    return ALFA_DIR


# Modules of ROS tests that start one node at a time, with nothing paced by the wall clock: a group
# of their own (one colcon build, on either worker), so the graphs' worker is not the whole run.
OWN_GROUP = {"test_workspace_ros2_run"}


def pytest_collection_modifyitems(config, items):
    """`make test` runs two workers (pytest-xdist, --dist loadgroup): every test that starts ROS
    processes in one group, on one worker, one graph at a time (two graphs at once on two cores
    halved each other's pace); the unit tests on the other worker meanwhile."""
    for item in items:
        if item.module.__name__ in OWN_GROUP:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
        elif item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.xdist_group("ros_graphs"))
            # A lock-step start the launcher refuses (the bag missed the first /clock tick: the
            # matching race the held start removed, docs/lockstep.md; none in 20 starts in a row
            # nor in the suite since) is run once more, as a net; any other failure is not. Not
            # in test_lockstep_start.py, whose point is to catch a refused start.
            if item.module.__name__ != "test_lockstep_start":
                item.add_marker(pytest.mark.flaky(reruns=1, only_rerun=["start refused"]))
