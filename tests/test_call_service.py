"""node_utils.call_service sends a request again when its response does not come (Fast DDS drops a
response whose reader the server has not matched yet); here a server that answers its first
request too late stands in for the lost response."""

from __future__ import annotations

import threading
import time

import pytest
from q2p_runtime.node_utils import call_service
from ros_harness import Probe

pytestmark = pytest.mark.ros


@pytest.fixture
def slow_first_server(ros_env):
    """A /slow/list_parameters whose first answer comes after 3 s, the rest at once; each answer
    names the request it answers ("1", "2", ...)."""
    import rclpy
    from rcl_interfaces.srv import ListParameters
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("slow", context=context, start_parameter_services=False)
    requests = []

    def answer(request, response):
        requests.append(time.monotonic())
        count = len(requests)
        if count == 1:
            time.sleep(3.0)
        response.result.names = [str(count)]
        return response

    node.create_service(ListParameters, "/slow/list_parameters", answer, callback_group=ReentrantCallbackGroup())
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield requests
    if requests:  # let the slow answer go out before its node goes
        time.sleep(max(0.0, requests[0] + 3.2 - time.monotonic()))
    executor.shutdown()
    thread.join(5.0)
    node.destroy_node()
    rclpy.shutdown(context=context)
    context.destroy()


def test_an_unanswered_request_is_sent_again(slow_first_server, ros_env):
    from rcl_interfaces.srv import ListParameters

    with Probe(env=ros_env) as probe:
        # An answer at all is one within timeout_s: the first request is never answered in time.
        response = call_service(probe.node, ListParameters, "/slow/list_parameters", ListParameters.Request(),
                                timeout_s=2.5, resend_s=0.5)
    assert response is not None and list(response.result.names) == ["2"]


def test_without_a_resend_the_late_answer_misses_the_timeout(slow_first_server, ros_env):
    from rcl_interfaces.srv import ListParameters

    with Probe(env=ros_env) as probe:
        response = call_service(probe.node, ListParameters, "/slow/list_parameters", ListParameters.Request(),
                                timeout_s=1.5, resend_s=10.0)
    assert response is None
    assert len(slow_first_server) == 1
