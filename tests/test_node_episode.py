"""node_utils.on_new_episode: a parameter set that gives `episode` a new value starts the node's
episode once, after the set's other values are in the node's cfg; an equal value (a re-sent
request) starts nothing; an out-of-range value is refused by ROS; an episode the node cannot start
ends the node with exit code 2, naming why. One node in this process (no graph)."""

from __future__ import annotations

import pytest
from q2p_runtime.node_utils import EPISODE, Param, Q2pNode, declare_parameters, on_new_episode

pytestmark = pytest.mark.ros

PARAMS = [Param("spawn_m", [0.0, 0.0, 200.0], "a vector"), Param("speed_mps", 18.0, "a float", 10.0, 40.0), EPISODE]


@pytest.fixture
def node(ros_env):
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    node = Q2pNode("episode_probe", context=context, start_parameter_services=False)
    node.cfg = declare_parameters(node, PARAMS)
    node.started = []

    def start():
        if node.cfg["speed_mps"] > 39.0:
            raise ValueError("no trim at that airspeed")
        node.started.append((node.cfg["episode"], list(node.cfg["spawn_m"]), node.cfg["speed_mps"]))

    on_new_episode(node, node.cfg, PARAMS, start)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def _set(node, **values):
    from rclpy.parameter import Parameter

    return node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])


def test_a_new_episode_starts_once_with_the_sets_values(node):
    assert _set(node, spawn_m=[1.0, 2.0, 150.0], speed_mps=20.0, episode=1).successful
    assert node.started == [(1, [1.0, 2.0, 150.0], 20.0)]
    assert isinstance(node.cfg["spawn_m"], list)  # as declare_parameters gave it, not a ROS array
    assert _set(node, episode=1).successful  # the same request again: no second reset
    assert _set(node, speed_mps=25.0).successful  # another value alone: kept for the next episode
    assert len(node.started) == 1 and node.cfg["speed_mps"] == 25.0
    assert _set(node, episode=2).successful
    assert node.started[-1] == (2, [1.0, 2.0, 150.0], 25.0)


def test_an_episode_out_of_range_is_refused(node):
    result = _set(node, episode=-1)
    assert not result.successful and node.started == [] and node.cfg["episode"] == 0


def test_an_episode_the_node_cannot_start_ends_it(node):
    assert _set(node, speed_mps=39.5, episode=3).successful  # in range: set, then the start fails
    assert node.started == []
    assert node.exit_code == 2 and "episode 3: no trim at that airspeed" in node.exit_reason
