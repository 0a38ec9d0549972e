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
def short_pitch_runs(tmp_path_factory):
    """The lock-step runs test_launch_e2e, test_lockstep_start and test_mimicry_loop share
    (tests/lockstep_runs.py): their graph tests are in ros_graphs, on one worker, one session."""
    from lockstep_runs import ShortPitchRuns

    return ShortPitchRuns(tmp_path_factory.mktemp("short_pitch"))


@pytest.fixture(scope="session")
def alfa_dir() -> Path:
    if not ALFA_DIR.is_dir():
        raise FileNotFoundError(f"the ALFA flight is expected in {ALFA_DIR} (the repository's data/)")
    return ALFA_DIR


# Modules (or module::test) of ROS tests that run no graph whose pace matters: one node (or a node
# and its scenario player) fed by the test or a service call, asserting what the node does whatever
# the machine's load (its stamps, its counts, its answer), not how fast a closed loop flies. Each is
# a group of its own (one colcon build for test_workspace_ros2_run), on whichever worker is free,
# beside the graphs as the unit tests are, so the graphs' worker is not the whole run. Lock-step and
# real-time graphs, and tests that start every node at once (test_node_signals, test_launch_e2e's
# parameter check: both cores busy for seconds), stay in ros_graphs, one at a time.
OWN_GROUP = {
    "test_workspace_ros2_run",
    "test_target_model_node",
    "test_mpc_node",
    "test_quad_sim_node",
    "test_call_service",
    "test_px4_like_streams",
    "test_supervisor_abort",
    "test_run_node_startup",
    "test_node_lifecycle",  # one lifecycle node in the test's own process
    # One quad_sim that waits out its start-up timeout (8 s) for a target that never comes; the
    # module's other test starts every node at once and stays in ros_graphs.
    "test_node_signals::test_a_node_that_asks_to_exit_ends_with_its_code_and_final_status",
}


def pytest_collection_modifyitems(config, items):
    """`make test` runs two workers (pytest-xdist, --dist loadgroup): every other test that starts
    ROS processes in one group, on one worker, one graph at a time (two graphs at once on two cores
    halved each other's pace); the unit tests and the OWN_GROUP modules on the other worker
    meanwhile, and on both once the graphs are done."""
    for item in items:
        module, test = item.module.__name__, f"{item.module.__name__}::{item.originalname}"
        if module in OWN_GROUP or test in OWN_GROUP:
            item.add_marker(pytest.mark.xdist_group(module if module in OWN_GROUP else test))
        elif item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.xdist_group("ros_graphs"))
            # A lock-step start the launcher refuses (the bag missed the first /clock tick: the
            # matching race the held start removed, docs/lockstep.md; none in 20 starts in a row
            # nor in the suite since) is run once more, as a net; any other failure is not. Not
            # in test_lockstep_start.py, whose point is to catch a refused start.
            if module != "test_lockstep_start":
                item.add_marker(pytest.mark.flaky(reruns=1, only_rerun=["start refused"]))
