"""target_model_node and scenario_player on topics, as separate processes (tests/ros_harness.py)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from ros_harness import NodeProcess, Probe

from q2p_msgs_py import contract, convert, frames

pytestmark = pytest.mark.ros

RATE_HZ = 120.0
NODES = 20
HORIZON_S = 1.0


def _latest_status(probe, topic):
    msgs = probe.received(topic)
    return convert.status_values(msgs[-1]) if msgs else {}


def _wait_status(probe, topic, predicate, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = _latest_status(probe, topic)
        if status and predicate(status):
            return status
        time.sleep(0.05)
    raise AssertionError(f"status never satisfied the condition; last: {_latest_status(probe, topic)}")


def _tick(probe, clock_pub, t_ns, timeout_s=10.0):
    """Publishes /clock = t_ns (again every 0.5 s, as a clock owner does until answered: the first
    ones may go out before discovery) until the reference stamped t_ns arrives; returns it."""
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock = convert.ns_to_stamp(t_ns)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        clock_pub.publish(msg)
        resend = time.monotonic() + 0.5
        while time.monotonic() < resend:
            for ref in probe.received(contract.TARGET_REFERENCE)[-3:]:
                if convert.stamp_to_ns(ref.header.stamp) == t_ns:
                    return ref
            time.sleep(0.002)
    raise AssertionError(f"no reference for the tick at {t_ns} ns")


def _command(stamp_ns, offsets, values, joints=contract.X8_CONTROL_JOINTS):
    return convert.controls_to_joint_trajectory(offsets, np.asarray(values, float), joints, stamp_ns)


def test_real_time_odom_rate_and_reference_shape(ros_env):
    params = {"rate_hz": RATE_HZ, "reference_nodes": NODES, "horizon_s": HORIZON_S}
    with Probe(env=ros_env) as probe:
        for topic in (contract.TARGET_ODOM, contract.TARGET_REFERENCE, contract.TARGET_STATUS):
            probe.listen(topic)
        with NodeProcess("target_model_node", ros_env, params) as target, NodeProcess(
            "scenario_player", ros_env, {"scenario": "pitch_disturbance", "disturbance_time_s": 1.0}
        ) as player:
            try:
                probe.wait_for(contract.TARGET_REFERENCE, 25, timeout_s=30.0)
                # The next 360 odometry messages (3 s at 120 Hz), however long they take to come.
                first = len(probe.received(contract.TARGET_ODOM))
                probe.wait_for(contract.TARGET_ODOM, first + 360, timeout_s=60.0)
                now_ns = probe.node.get_clock().now().nanoseconds
                status = _wait_status(probe, contract.TARGET_STATUS, lambda s: s["commands"] > 50)
            finally:
                print(target.output()[-3000:], player.output()[-2000:])
            assert target.alive() and player.alive()
    odoms = probe.received(contract.TARGET_ODOM)[first : first + 360]
    stamps = np.array([convert.stamp_to_ns(m.header.stamp) for m in odoms])
    # Every step of the rate_hz grid, in order, none missed (a late timer catches up), and paced
    # by the clock: never ahead of it, however loaded the machine is.
    assert np.all(np.abs(np.diff(stamps) - 1e9 / RATE_HZ) <= 1.0), np.diff(stamps)
    assert stamps[-1] <= now_ns
    assert odoms[-1].child_frame_id == contract.TARGET_BODY_FRAME and odoms[-1].header.frame_id == contract.WORLD_FRAME
    refs = probe.received(contract.TARGET_REFERENCE)
    for ref in refs[-10:]:
        _, times, states = convert.multidof_trajectory_to_states(ref, contract.TARGET_STATE_JOINT)
        assert len(times) == NODES + 1
        np.testing.assert_allclose(np.diff(times), HORIZON_S / NODES, atol=1e-9)
        assert times[0] == 0.0 and times[-1] == pytest.approx(HORIZON_S)
        assert np.all(np.linalg.norm(states[:, 3:6], axis=1) > 10.0)  # flying
    assert status["rejected_total"] == 0 and status["source"] == "jsbsim" and status["stale_command_holds"] == 0


def test_lockstep_ticks_initial_odometry_and_prediction_equals_flight(ros_env):
    """The probe owns /clock. Before the first tick the target re-publishes its initial odometry
    (stamp 0); per tick it steps, then publishes the reference stamped t_k once the policy command
    stamped t_k is in; a repeated tick re-sends. The reference published at t_k is the odometry the
    target then flies (the scenario player's windows are one schedule), within 0.05 m."""
    common = {"use_sim_time": True}
    with Probe(env=ros_env) as probe:
        for topic in (contract.TARGET_ODOM, contract.TARGET_REFERENCE, contract.TARGET_STATUS):
            probe.listen(topic)
        clock_pub = probe.publisher(contract.CLOCK)
        with NodeProcess("target_model_node", ros_env, {**common, "lockstep_timeout_s": 5.0}) as target, NodeProcess(
            "scenario_player", ros_env, {**common, "scenario": "roll_disturbance", "disturbance_time_s": 0.3}
        ) as player:
            try:
                initial = probe.wait_for(contract.TARGET_ODOM, 2, timeout_s=30.0)
                assert all(convert.stamp_to_ns(m.header.stamp) == 0 for m in initial)
                x0, _ = convert.state_ned_from_odometry(initial[0])
                np.testing.assert_allclose(x0[0:3], [0.0, 0.0, -200.0], atol=1e-6)
                from rosgraph_msgs.msg import Clock

                references = {}
                for k in range(0, 76):
                    t_ns = k * 20_000_000
                    references[t_ns] = _tick(probe, clock_pub, t_ns)
                # A repeated tick re-sends the reference of that tick.
                n_before = len(probe.received(contract.TARGET_REFERENCE))
                msg = Clock()
                msg.clock = convert.ns_to_stamp(t_ns)
                clock_pub.publish(msg)
                probe.wait_for(contract.TARGET_REFERENCE, n_before + 1, timeout_s=5.0)
                assert convert.stamp_to_ns(probe.received(contract.TARGET_REFERENCE)[-1].header.stamp) == t_ns
                status = _wait_status(probe, contract.TARGET_STATUS, lambda s: s["references"] >= 76)
            finally:
                print(target.output()[-3000:], player.output()[-2000:])
            assert target.alive() and player.alive()
    assert status["deadline_misses"] == 0 and status["rejected_total"] == 0
    odom = {convert.stamp_to_ns(m.header.stamp): convert.state_ned_from_odometry(m)[0] for m in probe.received(contract.TARGET_ODOM)}
    step_ns = np.array(sorted(odom))
    assert np.all(np.abs(step_ns / (1e9 / 120.0) - np.round(step_ns / (1e9 / 120.0))) < 1e-3)  # the 120 Hz grid
    compared = 0
    for t_ns, ref in references.items():
        if t_ns % 50_000_000:  # ticks on the 120 Hz grid: t_k multiple of 50 ms
            continue
        _, times, states = convert.multidof_trajectory_to_states(ref)
        for off, x_ref in zip(times, states, strict=True):
            stamp = t_ns + convert.s_to_ns(off)
            near = step_ns[np.argmin(np.abs(step_ns - stamp))]
            if abs(near - stamp) < 1000 and near in odom:
                assert np.linalg.norm(x_ref[:3] - odom[near][:3]) < 0.05
                compared += 1
    assert compared > 30
    # The disturbance happened: the aircraft rolled left.
    assert min(x[6] for x in odom.values()) < -0.1


def test_bad_commands_are_rejected_clipped_or_timed_out_and_the_node_stays_up(ros_env):
    with Probe(env=ros_env) as probe:
        probe.listen(contract.TARGET_STATUS)
        probe.listen(contract.TARGET_ODOM)
        pub = probe.publisher(contract.POLICY_COMMAND)
        with NodeProcess("target_model_node", ros_env, {"command_timeout_s": 0.5}) as target:
            try:
                probe.wait_for(contract.TARGET_ODOM, 5, timeout_s=30.0)
                now = lambda: probe.node.get_clock().now().nanoseconds  # noqa: E731
                good = [[0.0, 0.07, 0.12, 0.0], [0.0, 0.07, 0.12, 0.0]]
                # Good commands until the node has one (the publisher is matched by then).
                deadline = time.monotonic() + 20.0
                while _latest_status(probe, contract.TARGET_STATUS).get("commands", 0) < 1:
                    assert time.monotonic() < deadline, "the node never counted a command"
                    pub.publish(_command(now(), [0.0, 0.5], good))
                    time.sleep(0.1)
                for _ in range(3):  # a flood of one kind is counted, logged once
                    pub.publish(_command(now(), [0.0, 0.5], [[np.nan, 0.07, 0.12, 0.0], good[1]]))
                pub.publish(_command(now(), [0.0, 0.5], [[0.0, np.inf, 0.12, 0.0], good[1]]))
                pub.publish(_command(now(), [0.0, 0.5], good, joints=("aileron", "elevator", "throttle", "flaps")))
                pub.publish(_command(now(), [0.5, 0.2], good))  # times not increasing
                pub.publish(_command(now(), [0.0, 0.5], [[0.0, 1.7, 0.12, 0.0], [0.0, 0.07, -0.3, 0.0]]))
                status = _wait_status(
                    probe,
                    contract.TARGET_STATUS,
                    lambda s: s.get("rejected_non_finite", 0) == 4 and s.get("clipped_commands", 0) == 1
                    and s.get("rejected_joint_names", 0) == 1 and s.get("rejected_time_order", 0) == 1,
                )
                assert status["clipped_values"] == 2 and status["level"] == convert.LEVEL_WARN
                assert not status["holding_trim"]
                # No more commands: after command_timeout_s the X8 flies its trim controls.
                status = _wait_status(probe, contract.TARGET_STATUS, lambda s: s["holding_trim"] and s["stale_command_holds"] > 30)
                n = len(probe.received(contract.TARGET_ODOM))
                probe.wait_for(contract.TARGET_ODOM, n + 30, timeout_s=30.0)  # still stepping (at its pace)
                assert target.alive()
            finally:
                output = target.output()
                print(output[-3000:])
    assert output.count("kind non_finite") == 1  # logged once for four rejections


def test_flight_log_replay_on_the_same_topics(ros_env, alfa_dir):
    """The ALFA flight, in lock-step: its start placed at initial_position_enu_m (initial odometry
    before the first tick), then odometry and references per tick like the JSBSim source."""
    params = {
        "use_sim_time": True,
        "source": "flight_log",
        "flight_log_path": str(alfa_dir),
        "flight_log_format": "alfa",
        "flight_log_start_s": 5.0,
        "flight_log_end_s": 116.0,
        "initial_position_enu_m": [10.0, 20.0, 30.0],
        "lockstep_wait_for_policy": False,
    }

    with Probe(env=ros_env) as probe:
        for topic in (contract.TARGET_ODOM, contract.TARGET_REFERENCE, contract.TARGET_STATUS):
            probe.listen(topic)
        clock_pub = probe.publisher(contract.CLOCK)
        with NodeProcess("target_model_node", ros_env, params) as target:
            try:
                first = probe.wait_for(contract.TARGET_ODOM, 1, timeout_s=30.0)[0]
                for k in range(1, 51):
                    _tick(probe, clock_pub, k * 20_000_000)
                status = _wait_status(probe, contract.TARGET_STATUS, lambda s: s["references"] >= 50)
            finally:
                print(target.output()[-3000:])
            assert target.alive()
    assert convert.stamp_to_ns(first.header.stamp) == 0
    x0, _ = convert.state_ned_from_odometry(first)
    np.testing.assert_allclose(frames.ned_to_enu_position(x0[0:3]), [10.0, 20.0, 30.0], atol=1e-6)
    assert status["source"] == "flight_log" and status["deadline_misses"] == 0
    # A tick the probe repeated (its answer not seen within 0.5 s, as on a loaded machine) has its
    # last odometry re-sent, by design (docs/lockstep.md): judge the steps, once each, in order.
    odoms = {}
    for m in probe.received(contract.TARGET_ODOM):
        stamp_ns = convert.stamp_to_ns(m.header.stamp)
        if stamp_ns > 0:
            assert stamp_ns >= max(odoms, default=0), "odometry out of order"
            odoms.setdefault(stamp_ns, m)
    step_ns = 1e9 / 120.0
    assert np.allclose(np.array(list(odoms)) / step_ns, np.arange(1, 121), atol=1e-3)  # 1 s at 120 Hz
    odoms = list(odoms.values())
    _, times, states = convert.multidof_trajectory_to_states(probe.received(contract.TARGET_REFERENCE)[-1])
    assert len(times) == 21
    ground_speed = np.linalg.norm(frames.velocity_world_from_state_ned(states)[:, :2], axis=1)
    assert np.all((ground_speed > 10.0) & (ground_speed < 30.0))
    # The reference at 1 s starts where the replay is at 1 s (the tick falls on a 120 Hz step).
    x_1s, _ = convert.state_ned_from_odometry(odoms[-1])
    np.testing.assert_allclose(states[0], x_1s, atol=1e-6)


def test_engagement_from_the_platform_odometry(ros_env):
    with Probe(env=ros_env) as probe:
        probe.listen(contract.TARGET_ODOM)
        with NodeProcess("target_model_node", ros_env, {"engage_from_platform": True}) as target:
            try:
                # Both ends matched first: the engagement's own odometry must not go out before
                # the probe hears it (under load discovery matches endpoints in any order).
                probe.wait_listened(contract.TARGET_ODOM)
                pub = probe.publisher(contract.PLATFORM_ODOM, matched=1)
                yaw_ned = np.radians(60.0)
                x_platform = np.array([5.0, -3.0, -12.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_ned, 0.0, 0.0, 0.0])
                deadline = time.monotonic() + 30.0
                while not probe.received(contract.TARGET_ODOM) and time.monotonic() < deadline:
                    pub.publish(convert.odometry_from_state_ned(x_platform, 0))
                    time.sleep(0.1)
                first = probe.wait_for(contract.TARGET_ODOM, 1, timeout_s=1.0)[0]
            finally:
                print(target.output()[-3000:])
            assert target.alive()
    x, _ = convert.state_ned_from_odometry(first)
    np.testing.assert_allclose(x[0:3], x_platform[0:3], atol=0.2)  # at most one step of flight away
    assert x[8] == pytest.approx(yaw_ned, abs=1e-3)
    assert np.linalg.norm(x[3:6]) == pytest.approx(18.0, abs=0.1)  # a hovering platform: the X8 trim speed


def test_lockstep_without_a_policy_counts_deadline_misses_and_goes_on(ros_env):
    params = {"use_sim_time": True, "lockstep_timeout_s": 0.2}
    with Probe(env=ros_env) as probe:
        probe.listen(contract.TARGET_REFERENCE)
        probe.listen(contract.TARGET_STATUS)
        clock_pub = probe.publisher(contract.CLOCK)
        with NodeProcess("target_model_node", ros_env, params) as target:
            try:
                for k in range(3):
                    _tick(probe, clock_pub, k * 20_000_000)
                status = _wait_status(probe, contract.TARGET_STATUS, lambda s: s["references"] >= 3)
            finally:
                print(target.output()[-3000:])
            assert target.alive()
    assert status["deadline_misses"] == 3 and status["holding_trim"] is False and status["commands"] == 0


def test_scenario_player_publishes_its_schedule_window_per_tick(ros_env, tmp_path):
    from rosgraph_msgs.msg import Clock

    from q2p_target_model import scenarios

    path = tmp_path / "steps.yaml"
    path.write_text("points:\n  - {t: 0.0, elevator: trim, throttle: trim}\n  - {t: 0.5, elevator: -0.3}\n  - {t: 0.9, aileron: 0.2}\n")
    params = {"use_sim_time": True, "scenario": "file", "command_file": str(path), "horizon_s": 1.0}
    with Probe(env=ros_env) as probe:
        probe.listen(contract.POLICY_COMMAND)
        clock_pub = probe.publisher(contract.CLOCK)
        with NodeProcess("scenario_player", ros_env, params) as player:
            try:
                got = {}
                for t_ns in (0, 20_000_000, 600_000_000):
                    msg = Clock()
                    msg.clock = convert.ns_to_stamp(t_ns)
                    deadline = time.monotonic() + 20.0
                    while t_ns not in got and time.monotonic() < deadline:
                        clock_pub.publish(msg)
                        time.sleep(0.3)
                        for m in probe.received(contract.POLICY_COMMAND):
                            got.setdefault(convert.stamp_to_ns(m.header.stamp), m)
                    assert t_ns in got, t_ns
                n = len(probe.received(contract.POLICY_COMMAND))
                clock_pub.publish(msg)  # repeated tick: re-sent
                probe.wait_for(contract.POLICY_COMMAND, n + 1, timeout_s=5.0)
            finally:
                print(player.output()[-2000:])
            assert player.alive()
    from q2p_target_model.x8 import X8

    schedule = scenarios.load_schedule(path, X8.load().trim(18.0, 200.0))
    for t_ns, msg in got.items():
        _, offsets, values = convert.joint_trajectory_to_controls(msg, contract.X8_CONTROL_JOINTS)
        expected_offsets, expected_values = schedule.window(t_ns * 1e-9, 1.0)
        np.testing.assert_allclose(offsets, expected_offsets, atol=1e-9)
        np.testing.assert_allclose(values, expected_values, atol=1e-12)
    assert len(convert.joint_trajectory_to_controls(got[20_000_000], contract.X8_CONTROL_JOINTS)[1]) == 4  # 0, 0.48, 0.88, 1.0


def test_flight_log_in_real_time_is_held_until_the_first_motor_command(ros_env, alfa_dir):
    """Real time: the replay must not run before the controller does (it would leave the platform
    to join it mid-flight). Held at its start (the same odometry re-sent, references from time 0)
    until the first motor command, whose stamp is then the replay's time 0."""
    params = {
        "source": "flight_log", "flight_log_path": str(alfa_dir), "flight_log_format": "alfa",
        "flight_log_end_s": 116.0, "initial_position_enu_m": [10.0, 20.0, 30.0],
    }
    with Probe(env=ros_env) as probe:
        # The start steps the replay from the command's stamp (100 ms ago) to now in one burst of
        # ~12 odometry messages, more than the contract's depth: the probe listens deeper.
        for topic in (contract.TARGET_ODOM, contract.TARGET_REFERENCE, contract.TARGET_STATUS):
            probe.listen(topic)
        with NodeProcess("target_model_node", ros_env, params) as target:
            try:
                probe.wait_for(contract.TARGET_REFERENCE, 10, timeout_s=30.0)
                motor_pub = probe.publisher(contract.MOTOR_COMMAND, matched=1)
                time.sleep(1.0)
                held = _wait_status(probe, contract.TARGET_STATUS, lambda s: s["waiting_for_controller"])
                n_held_refs = len(probe.received(contract.TARGET_REFERENCE))
                sent_ns = probe.node.get_clock().now().nanoseconds
                stamp_ns = sent_ns - 100_000_000  # the odometry the first plan was solved from
                motor_pub.publish(convert.controls_to_joint_trajectory(
                    [0.0, 0.05], np.full((2, 4), 0.5), contract.MOTOR_JOINTS, stamp_ns))
                started = _wait_status(probe, contract.TARGET_STATUS, lambda s: not s["waiting_for_controller"])
                time.sleep(0.5)
            finally:
                print(target.output()[-3000:])
            assert target.alive()
            assert "started at the controller's first motor command" in target.output()
    assert held["target_time_s"] == 0.0 and started["target_time_s"] > 0.0
    odoms = [convert.state_ned_from_odometry(m) for m in probe.received(contract.TARGET_ODOM)]
    start_ned = frames.enu_to_ned_position([10.0, 20.0, 30.0])
    before = [(x, t) for x, t in odoms if t < stamp_ns]
    assert len(before) >= 3 and len({t for _, t in before}) == 1  # the initial odometry, re-sent
    for x, _ in before:
        np.testing.assert_allclose(x[0:3], start_ned, atol=1e-6)
    at_zero = [x for x, t in odoms if t == stamp_ns]
    assert at_zero
    np.testing.assert_allclose(at_zero[0][0:3], start_ned, atol=1e-6)
    after = sorted((t, x) for x, t in odoms if t > stamp_ns)
    # 120 Hz steps from the command's stamp on, at the log's ~18 m/s.
    assert after[0][0] == stamp_ns + 8_333_333
    t_last, x_last = after[-1]
    speed = np.linalg.norm(x_last[0:3] - start_ned) / ((t_last - stamp_ns) * 1e-9)
    assert 12.0 < speed < 25.0
    # References while held: the flight from its time 0 (stamped with the node's clock) ...
    refs = probe.received(contract.TARGET_REFERENCE)
    _, _, held_states = convert.multidof_trajectory_to_states(refs[n_held_refs - 1])
    np.testing.assert_allclose(held_states[0, 0:3], start_ned, atol=1e-6)
    # ... then from where the replay is at the reference's stamp.
    ref = refs[-1]
    _, _, states = convert.multidof_trajectory_to_states(ref)
    assert np.linalg.norm(states[0, 0:3] - start_ned) / ((convert.stamp_to_ns(ref.header.stamp) - stamp_ns) * 1e-9) \
        == pytest.approx(speed, rel=0.2)
