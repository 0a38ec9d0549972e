"""mpc_node as its own process, fed a reference and odometry by the test over topics."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from q2p_mpc_node.references import straight_line
from q2p_vehicle.params import QuadParams
from ros_harness import NodeProcess, Probe

from q2p_msgs_py import contract, convert

pytestmark = pytest.mark.ros

N = 20
T_S = 1.0
TICK_NS = 20_000_000  # 50 Hz
LINE = straight_line(speed_mps=18.0, duration_s=30.0)
PARAMS = {"nodes": N, "horizon_s": T_S, "codegen": False}


def _reference_msg(t_ns: int, corrupt: bool = False, origin_ns: int = 0, extra_nodes: int = 0):
    """The line's horizon from t_ns (and extra_nodes beyond it), with the line's time 0 at origin_ns."""
    times = np.arange(N + 1 + extra_nodes) * (T_S / N)
    states = LINE.at((t_ns - origin_ns) * 1e-9 + times)
    msg = convert.states_to_multidof_trajectory(times, states, t_ns, contract.TARGET_STATE_JOINT)
    if corrupt:
        msg.points[3].transforms[0].translation.z = float("nan")
    return msg


def _odom_msg(t_ns: int, x_ned):
    return convert.odometry_from_state_ned(x_ned, t_ns)


def _status(probe, predicate, timeout_s=20.0):
    msgs = probe.wait_for(contract.MPC_STATUS, 1, timeout_s, lambda m: predicate(convert.status_values(m)))
    return convert.status_values(msgs[-1])


def _check_command(msg, stamp_ns):
    stamp, times, values = convert.joint_trajectory_to_controls(msg, contract.MOTOR_JOINTS)
    assert stamp == stamp_ns
    assert values.shape == (N, 4)
    np.testing.assert_allclose(times, np.arange(N) * T_S / N, atol=1e-9)
    assert np.all(np.isfinite(values)) and np.all((values >= 0.0) & (values <= 1.0))
    return values


def test_lockstep_one_command_per_tick_with_a_plan_of_n_points(ros_env):
    with NodeProcess("mpc_node", ros_env, params={**PARAMS, "use_sim_time": True}) as node, Probe(env=ros_env) as probe:
        for topic in (contract.MOTOR_COMMAND, contract.MPC_PLAN, contract.MPC_STATUS):
            probe.listen(topic)
        ref_pub, odom_pub = probe.publisher(contract.TARGET_REFERENCE), probe.publisher(contract.PLATFORM_ODOM)
        # Before any input: no command, and the status says why.
        status = _status(probe, lambda v: "waiting for reference and odometry" in str(v.get("waiting_for")))
        assert status["solves"] == 0
        assert not probe.received(contract.MOTOR_COMMAND)

        # Discovery: repeat tick 0 (as quad_sim does) until the first command comes back.
        x = LINE.at(0.0)
        deadline = time.monotonic() + 30.0
        while not probe.received(contract.MOTOR_COMMAND) and time.monotonic() < deadline:
            odom_pub.publish(_odom_msg(0, x))
            ref_pub.publish(_reference_msg(0))
            time.sleep(0.3)
        assert probe.received(contract.MOTOR_COMMAND), node.output()[-3000:]

        # Ticks 1..K: the odometry first, the reference later: no command until both are held.
        ticks = 25
        for k in range(1, ticks + 1):
            t_ns = k * TICK_NS
            odom_pub.publish(_odom_msg(t_ns, LINE.at(t_ns * 1e-9)))
            time.sleep(0.02)
            assert not [m for m in probe.received(contract.MOTOR_COMMAND) if convert.stamp_to_ns(m.header.stamp) == t_ns]
            ref_pub.publish(_reference_msg(t_ns))
            probe.wait_for(
                contract.MOTOR_COMMAND, 1, 10.0, lambda m, t=t_ns: convert.stamp_to_ns(m.header.stamp) == t
            )
        commands = probe.received(contract.MOTOR_COMMAND)
        stamps = sorted({convert.stamp_to_ns(m.header.stamp) for m in commands})
        assert stamps == [k * TICK_NS for k in range(ticks + 1)]  # every tick, once solved
        last = [m for m in commands if convert.stamp_to_ns(m.header.stamp) == ticks * TICK_NS][-1]
        _check_command(last, ticks * TICK_NS)

        plans = probe.wait_for(contract.MPC_PLAN, 1, 5.0, lambda m: convert.stamp_to_ns(m.header.stamp) == ticks * TICK_NS)
        _, plan_times, plan_states = convert.multidof_trajectory_to_states(plans[-1], contract.PLATFORM_STATE_JOINT)
        assert plan_states.shape == (N + 1, 12)
        # The plan starts at the odometry it was solved from (frames and conversions round-trip).
        np.testing.assert_allclose(plan_states[0], LINE.at(ticks * TICK_NS * 1e-9), atol=1e-6)
        np.testing.assert_allclose(plan_times, np.arange(N + 1) * T_S / N, atol=1e-9)
        status = _status(probe, lambda v: v.get("solves", 0) >= ticks + 1)
        assert status["mode"] == "lockstep" and status["failures"] == 0 and status["waiting_for"] == ""
        for key in ("solve_time_ms", "iterations", "solver_status", "cost", "saturated_fraction",
                    "fallbacks_hover", "fallbacks_shifted_plan", "rejected_total", "deadline_misses",
                    "mimicry_margin", "margin_limiting", "margin_ref_thrust", "margin_plan_thrust", "rescues",
                    "last_divergence"):
            assert key in status
        # An 18 m/s line is flyable: the margin is the thrust headroom it leaves, the weight and the
        # drag held (q2p_mpc_node.margin): 1 - hypot(m g, d v) / max thrust.
        vehicle = QuadParams()
        need_n = math.hypot(vehicle.weight_n, vehicle.linear_drag_n_per_mps[0] * 18.0)
        assert status["mimicry_margin"] == pytest.approx(1 - need_n / (4 * vehicle.max_thrust_per_motor_n), abs=1e-3)
        assert status["rescues"] == 0

        # A repeated tick is a request to re-send: the same command comes again, no new solve.
        before = len(probe.received(contract.MOTOR_COMMAND))
        odom_pub.publish(_odom_msg(ticks * TICK_NS, LINE.at(ticks * TICK_NS * 1e-9)))
        probe.wait_for(contract.MOTOR_COMMAND, before + 1, 10.0)
        assert node.alive()


def _stamps(msgs) -> list[int]:
    return [convert.stamp_to_ns(m.header.stamp) for m in msgs]


def _wait_for_command(probe, stamp_ns, timeout_s=20.0, node=None):
    try:
        probe.wait_for(contract.MOTOR_COMMAND, 1, timeout_s, lambda m: convert.stamp_to_ns(m.header.stamp) == stamp_ns)
    except TimeoutError as exc:
        got = _stamps(probe.received(contract.MOTOR_COMMAND))[-5:]
        raise AssertionError(f"no command for {stamp_ns}; last ones {got}\n{node.output()[-3000:] if node else ''}") from exc


def test_realtime_solves_each_odometry_for_its_stamp_at_most_at_the_control_rate(ros_env):
    """Real time: odometry at 100 Hz of stamp time, stamped at least 60 ms before the node's clock (a
    slow telemetry path), references stamped 60 ms newer than the odometry, then 60 ms older. Each
    command and plan must carry the stamp of an odometry it was solved from, start at that
    odometry's state, follow the reference read at the odometry's time, and come for every other
    odometry (the 50 Hz control rate), no more, no fewer.
    The test owns the odometry stamps and waits for each expected command before the next odometry
    (then waits 50 ms after one that must not be solved), so what is solved does not depend on how
    fast the machine is."""
    rate_hz, lag_ns, odom_step_ns = 50.0, 60_000_000, 10_000_000
    # Without drag a level quad on the 18 m/s line is in equilibrium: the plan from an odometry on
    # the line is the line, so a reference read at the wrong time shows as a plan off the line.
    # A long input timeout: after the switch to older references the node holds the newer one for
    # six solves (the older ones are rejected as stale), however long the machine takes for them.
    params = {
        **PARAMS, "use_sim_time": False, "control_rate_hz": rate_hz, "linear_drag_n_per_mps": [0.0, 0.0, 0.0],
        "input_timeout_s": 30.0,
    }
    with NodeProcess("mpc_node", ros_env, params=params) as node, Probe(env=ros_env) as probe:
        for topic in (contract.MOTOR_COMMAND, contract.MPC_PLAN, contract.MPC_STATUS):
            probe.listen(topic)
        ref_pub, odom_pub = probe.publisher(contract.TARGET_REFERENCE), probe.publisher(contract.PLATFORM_ODOM)
        _status(probe, lambda v: "waiting" in str(v.get("waiting_for")))
        # Discovery stamps are the clock's (the node's too) minus the lag; from then on the stamps
        # advance 20 ms per >= 50 ms of wall time (the pause after each unsolved odometry), so they
        # stay more than lag_ns behind the node's clock.
        clock = probe.node.get_clock()
        origin_ns = clock.now().nanoseconds - lag_ns
        stamp_ns = origin_ns

        def send(ref_offset_ns, corrupt=False, with_reference=True):
            nonlocal stamp_ns
            stamp_ns += odom_step_ns
            if with_reference:  # first, so the node holds it when the odometry comes
                # Two nodes (100 ms) more than the horizon: an older reference still covers it.
                ref_pub.publish(_reference_msg(stamp_ns + ref_offset_ns, corrupt, origin_ns, extra_nodes=2))
            # The platform on the line (open loop: the test is about the node, not the physics).
            odom_pub.publish(_odom_msg(stamp_ns, LINE.at((stamp_ns - origin_ns) * 1e-9)))
            return stamp_ns

        # Discovery: a period apart (each one due) until the first command comes back, then the
        # command for the last one sent.
        deadline = time.monotonic() + 30.0
        while not probe.received(contract.MOTOR_COMMAND) and time.monotonic() < deadline:
            stamp_ns = clock.now().nanoseconds - lag_ns - odom_step_ns
            last = send(lag_ns)
            time.sleep(0.3)
        assert probe.received(contract.MOTOR_COMMAND), node.output()[-3000:]
        _wait_for_command(probe, last)
        stamp_ns += odom_step_ns  # the loop's first odometry is a period after the last solved
        start = len(probe.received(contract.MOTOR_COMMAND))
        expected = []
        for ref_offset_ns in (+lag_ns, -lag_ns):  # the reference newer than the odometry, then older
            for k in range(30):
                if k % 2 == 0:  # a period after the last solve: due
                    expected.append(send(ref_offset_ns, corrupt=k % 10 == 4))
                    _wait_for_command(probe, expected[-1], node=node)
                else:  # half a period after it: not due
                    send(ref_offset_ns, with_reference=False)
                    time.sleep(0.05)
        commands = probe.received(contract.MOTOR_COMMAND)[start:]
        plans = {convert.stamp_to_ns(m.header.stamp): m for m in probe.received(contract.MPC_PLAN)}
        # One command for each odometry a period after the last solve, none for those between.
        assert _stamps(commands) == expected, node.output()[-3000:]
        for msg in commands:
            _check_command(msg, convert.stamp_to_ns(msg.header.stamp))
        # The plan starts at that odometry's state and follows the line read at the odometry's
        # time, not 60 ms (1.1 m at 18 m/s) earlier or later, as a reference read at its own
        # stamp would be.
        # Judged on the median plan: a one-QP-per-step controller may take a few solves to settle
        # after a restart of its warm start.
        probe.wait_for(contract.MPC_PLAN, 1, 10.0, lambda m: convert.stamp_to_ns(m.header.stamp) == expected[-1])
        plans = {convert.stamp_to_ns(m.header.stamp): m for m in probe.received(contract.MPC_PLAN)}
        errors = []
        for stamp in expected:
            assert stamp in plans
            _, times_s, states = convert.multidof_trajectory_to_states(plans[stamp], contract.PLATFORM_STATE_JOINT)
            t_s = (stamp - origin_ns) * 1e-9 + times_s
            np.testing.assert_allclose(states[0], LINE.at(t_s)[0], atol=1e-6)
            errors.append(
                [np.mean(np.abs(states[1:, 0] - LINE.at(t_s + shift_ns * 1e-9)[1:, 0])) for shift_ns in (0, -lag_ns, lag_ns)]
            )
        errors = np.array(errors)
        assert np.median(errors[:, 0]) < 0.1, errors[:, 0]
        assert np.median(np.min(errors[:, 1:], axis=1)) > 0.6, errors
        status = _status(probe, lambda v: v.get("rejected_non_finite", 0) >= 1)
        assert status["mode"] == "realtime" and status["failures"] == 0
        assert status["rejected_total"] >= status["rejected_non_finite"] >= 1
        # The command's age when published: at least the telemetry lag it was solved for.
        assert status["command_age_ms"] >= 1e-6 * lag_ns
        assert node.alive()


def test_realtime_solves_the_newest_odometry_after_a_long_solve(ros_env):
    """A solve much longer than the odometry period (the paper's SLSQP) leaves odometry waiting
    behind it: the next solve must be for the newest one, not the oldest (the contract's queue of
    10 is 180 ms old at 50 Hz).
    Each round sends 11 odometry messages, a period apart in stamp time, back to back. The node
    solves the one it takes first; the rest arrive during that solve, as long as sending them took
    less than one solve (checked against the node's own solve times; a round where it did not is
    sent again). So the node solves at most the first it took, one taken while the round was still
    coming, and then the last; solving each in turn would be 11 solves."""
    burst = 11
    params = {**PARAMS, "use_sim_time": False, "solver": "slsqp", "slsqp_max_iter": 15, "input_timeout_s": 60.0}
    step_ns = TICK_NS  # a control period apart: each one due
    with NodeProcess("mpc_node", ros_env, params=params) as node, Probe(env=ros_env) as probe:
        for topic in (contract.MOTOR_COMMAND, contract.MPC_STATUS):
            probe.listen(topic)
        ref_pub, odom_pub = probe.publisher(contract.TARGET_REFERENCE), probe.publisher(contract.PLATFORM_ODOM)
        _status(probe, lambda v: "waiting" in str(v.get("waiting_for")))
        # Stamps from the clock (the node's too): the platform's odometry in real time is stamped so.
        clock = probe.node.get_clock()
        origin_ns = clock.now().nanoseconds
        deadline = time.monotonic() + 60.0
        while not probe.received(contract.MOTOR_COMMAND) and time.monotonic() < deadline:
            t_ns = clock.now().nanoseconds
            ref_pub.publish(_reference_msg(t_ns, origin_ns=origin_ns))
            odom_pub.publish(_odom_msg(t_ns, LINE.at((t_ns - origin_ns) * 1e-9)))
            time.sleep(0.3)
        assert probe.received(contract.MOTOR_COMMAND), node.output()[-3000:]
        stamps = [0]
        for _ in range(5):
            base_ns = max(clock.now().nanoseconds, stamps[-1] + step_ns)  # after the last round's
            # The round's reference (a horizon plus the round's 200 ms); solves go on with the
            # previous one if this one comes later than the odometry.
            ref_pub.publish(_reference_msg(base_ns, origin_ns=origin_ns, extra_nodes=4))
            stamps = [base_ns + k * step_ns for k in range(burst)]
            before = len(probe.received(contract.MOTOR_COMMAND))
            sent_at = time.monotonic()
            for t_ns in stamps:
                odom_pub.publish(_odom_msg(t_ns, LINE.at((t_ns - origin_ns) * 1e-9)))
            send_ms = 1e3 * (time.monotonic() - sent_at)
            _wait_for_command(probe, stamps[-1], timeout_s=60.0, node=node)
            solved = [t for t in _stamps(probe.received(contract.MOTOR_COMMAND)[before:]) if t in stamps]
            solve_ms = [
                convert.status_values(m)["solve_time_ms"] for m in probe.received(contract.MPC_STATUS)
                if convert.stamp_to_ns(m.header.stamp) in solved and "solve_time_ms" in convert.status_values(m)
            ]
            if solve_ms and send_ms < min(solve_ms):
                break  # the premise held: judge this round
        else:
            pytest.fail(f"no round was sent within one solve (last: {send_ms:.1f} ms sent, solves {solve_ms} ms)")
        assert solved == sorted(set(solved)), solved  # each once, in order
        assert solved[-1] == stamps[-1]  # the newest is solved...
        assert len(solved) <= 3, solved  # ...without the ones queued before it
        # The status of the newest odometry's solve (an earlier one is of an earlier round's count).
        final = probe.wait_for(contract.MPC_STATUS, 1, 20.0, lambda m: convert.stamp_to_ns(m.header.stamp) >= stamps[-1])
        status = convert.status_values(final[-1])
        assert status["odometry_skipped"] >= burst - 3  # the replaced ones, counted
        assert node.alive()
