"""node_utils.Q2pLifecycleNode: configure reads the parameters as they are now, activate starts an
episode from them, deactivate ends it; a value set during an episode waits for the next one; an
out-of-range value is refused by ROS; an episode the node cannot start leaves it inactive, naming
why (at start-up: ParameterError, exit code 2); a real-time node refuses to end its episode; the
lifecycle's shutdown ends the process cleanly. One node in this process (no graph)."""

from __future__ import annotations

import pytest
from q2p_runtime.node_utils import (
    AUTOSTART,
    Param,
    ParameterError,
    Q2pLifecycleNode,
    current_parameters,
    declare_parameters,
)

pytestmark = pytest.mark.ros

PARAMS = [Param("spawn_m", [0.0, 0.0, 200.0], "a vector"), Param("speed_mps", 18.0, "a float", 10.0, 40.0), AUTOSTART]


class Probe(Q2pLifecycleNode):
    def __init__(self, context, overrides, lockstep=True):
        from rclpy.parameter import Parameter

        super().__init__("lifecycle_probe", context=context, start_parameter_services=False,
                         parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.lockstep = lockstep
        self.cfg = declare_parameters(self, PARAMS)
        self.started, self.ended = [], 0
        self.start_up()

    def configure(self):
        self.cfg = current_parameters(self, PARAMS)

    def start_episode(self):
        if self.cfg["speed_mps"] > 39.0:
            raise ValueError("no trim at that airspeed")
        self.started.append((list(self.cfg["spawn_m"]), self.cfg["speed_mps"]))

    def end_episode(self):
        self.ended += 1

    def episode_ends_by_transition(self):
        return self.lockstep


@pytest.fixture
def context(ros_env):
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    nodes = []
    yield lambda overrides=None, **kw: nodes.append(Probe(context, overrides or {}, **kw)) or nodes[-1]
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=context)


def _set(node, **values):
    from rclpy.parameter import Parameter

    return node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])


def _ok(result) -> bool:
    from rclpy.lifecycle import TransitionCallbackReturn

    return result == TransitionCallbackReturn.SUCCESS


def test_autostart_flies_the_first_episode_and_each_activation_is_the_next(context):
    node = context()
    assert node.active and node.started == [([0.0, 0.0, 200.0], 18.0)]
    assert _set(node, spawn_m=[1.0, 2.0, 150.0], speed_mps=20.0).successful
    assert len(node.started) == 1  # set during an episode: kept for the next one
    assert _ok(node.trigger_deactivate()) and not node.active and node.ended == 1
    assert _ok(node.trigger_activate()) and node.active
    assert node.started[-1] == ([1.0, 2.0, 150.0], 20.0) and isinstance(node.cfg["spawn_m"], list)
    assert node.episodes_started == 2


def test_without_autostart_the_node_waits_for_its_lifecycle(context):
    node = context({"autostart": False, "speed_mps": 25.0})
    assert not node.active and node.started == []
    assert _ok(node.trigger_configure()) and _ok(node.trigger_activate())
    assert node.started == [([0.0, 0.0, 200.0], 25.0)]


def test_an_out_of_range_value_is_refused(context):
    node = context()
    result = _set(node, speed_mps=400.0)
    assert not result.successful and node.get_parameter("speed_mps").value == 18.0


def test_an_episode_the_node_cannot_start_leaves_it_inactive_naming_why(context):
    node = context()
    assert _set(node, speed_mps=39.5).successful  # in range: set, then the episode cannot start
    assert _ok(node.trigger_deactivate())
    assert not _ok(node.trigger_activate())
    assert not node.active and len(node.started) == 1
    assert node.transition_error == "episode 2: no trim at that airspeed"
    assert _set(node, speed_mps=30.0).successful and _ok(node.trigger_activate())  # a good value: it flies
    assert node.started[-1][1] == 30.0 and node.episodes_started == 2


def test_a_start_up_that_cannot_start_its_episode_is_a_parameter_error(context):
    with pytest.raises(ParameterError, match="episode 1: no trim at that airspeed"):
        context({"speed_mps": 39.5})


def test_a_real_time_node_refuses_to_end_its_episode(context):
    node = context(lockstep=False)
    assert not _ok(node.trigger_deactivate())
    assert node.active and node.ended == 0 and "deactivate refused" in node.transition_error


def test_the_lifecycles_shutdown_ends_the_process_cleanly(context):
    node = context()
    assert _ok(node.trigger_shutdown())
    assert node.exit_code == 0 and node.exit_reason == "lifecycle shutdown" and not node.active
