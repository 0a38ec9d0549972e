"""mpc_node as its own process, fed a reference and odometry by the test over topics."""

from __future__ import annotations

import time

import numpy as np
import pytest
from q2p_mpc_node.references import straight_line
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
                    "fallbacks_hover", "fallbacks_shifted_plan", "rejected_total", "deadline_misses"):
            assert key in status

        # A repeated tick is a request to re-send: the same command comes again, no new solve.
        before = len(probe.received(contract.MOTOR_COMMAND))
        odom_pub.publish(_odom_msg(ticks * TICK_NS, LINE.at(ticks * TICK_NS * 1e-9)))
        probe.wait_for(contract.MOTOR_COMMAND, before + 1, 10.0)
        assert node.alive()


def test_realtime_solves_each_odometry_for_its_stamp_at_most_at_the_control_rate(ros_env):
    """Real time: odometry at ~100 Hz, 60 ms older than the node's clock (a slow telemetry path),
    references stamped 60 ms newer than the odometry, then 60 ms older. Each command and plan must
    carry the stamp of an odometry it was solved from, start at that odometry's state, follow the
    reference read at the odometry's time, and come at most at control_rate_hz."""
    rate_hz, lag_ns = 50.0, 60_000_000
    # Without drag a level quad on the 18 m/s line is in equilibrium: the plan from an odometry on
    # the line is the line, so a reference read at the wrong time shows as a plan off the line.
    params = {**PARAMS, "use_sim_time": False, "control_rate_hz": rate_hz, "linear_drag_n_per_mps": [0.0, 0.0, 0.0]}
    with NodeProcess("mpc_node", ros_env, params=params) as node, Probe(env=ros_env) as probe:
        for topic in (contract.MOTOR_COMMAND, contract.MPC_PLAN, contract.MPC_STATUS):
            probe.listen(topic)
        ref_pub, odom_pub = probe.publisher(contract.TARGET_REFERENCE), probe.publisher(contract.PLATFORM_ODOM)
        _status(probe, lambda v: "waiting" in str(v.get("waiting_for")))
        clock = probe.node.get_clock()
        origin_ns = clock.now().nanoseconds
        odom_stamps: set[int] = set()

        def feed(duration_s, ref_offset_ns, corrupt_every=0):
            end = time.monotonic() + duration_s
            i = 0
            while time.monotonic() < end:
                odom_ns = clock.now().nanoseconds - lag_ns
                # The platform on the line (open loop: the test is about the node, not the physics).
                odom_pub.publish(_odom_msg(odom_ns, LINE.at((odom_ns - origin_ns) * 1e-9)))
                odom_stamps.add(odom_ns)
                if i % 2 == 0:  # the reference at 50 Hz
                    corrupt = bool(corrupt_every) and i % corrupt_every == 2
                    # Two nodes (100 ms) more than the horizon: an older reference still covers it.
                    ref_pub.publish(_reference_msg(odom_ns + ref_offset_ns, corrupt, origin_ns, extra_nodes=2))
                i += 1
                time.sleep(0.01)

        feed(2.0, lag_ns)  # warm-up: discovery, first solves
        assert probe.received(contract.MOTOR_COMMAND), node.output()[-3000:]
        start = len(probe.received(contract.MOTOR_COMMAND))
        feed(1.5, +lag_ns, corrupt_every=10)  # the reference newer than the odometry
        feed(1.5, -lag_ns, corrupt_every=10)  # and older
        time.sleep(0.3)
        commands = probe.received(contract.MOTOR_COMMAND)[start:]
        plans = {convert.stamp_to_ns(m.header.stamp): m for m in probe.received(contract.MPC_PLAN)}
        stamps = sorted(convert.stamp_to_ns(m.header.stamp) for m in commands)
        assert len(stamps) > 20, node.output()[-3000:]
        # Stamped with the odometry solved for, once each.
        assert set(stamps) <= odom_stamps
        assert len(set(stamps)) == len(stamps)
        for msg in commands:
            _check_command(msg, convert.stamp_to_ns(msg.header.stamp))
        # At most control_rate_hz in odometry time (RealtimeSchedule: span / period + 1.4), and at
        # that rate when odometry comes faster; the median allows for a loaded machine.
        period_ns = int(1e9 / rate_hz)
        span_ns = stamps[-1] - stamps[0]
        assert len(stamps) <= span_ns / period_ns + 1.4
        assert np.median(np.diff(stamps)) * 1e-9 == pytest.approx(1.0 / rate_hz, abs=0.006)
        # The plan starts at that odometry's state and follows the line read at the odometry's
        # time, not 60 ms (1.1 m at 18 m/s) earlier or later, as a reference read at its own
        # stamp would be.
        # Judged on the median plan: a one-QP-per-step controller may take a few solves to settle
        # after a restart of its warm start (seen on a loaded machine: one plan 0.19 m off).
        errors = []
        for stamp in stamps:
            if stamp not in plans:
                continue
            _, times_s, states = convert.multidof_trajectory_to_states(plans[stamp], contract.PLATFORM_STATE_JOINT)
            t_s = (stamp - origin_ns) * 1e-9 + times_s
            np.testing.assert_allclose(states[0], LINE.at(t_s)[0], atol=1e-6)
            errors.append(
                [np.mean(np.abs(states[1:, 0] - LINE.at(t_s + shift_ns * 1e-9)[1:, 0])) for shift_ns in (0, -lag_ns, lag_ns)]
            )
        errors = np.array(errors)
        assert len(errors) > 20
        assert np.median(errors[:, 0]) < 0.1, errors[:, 0]
        assert np.median(np.min(errors[:, 1:], axis=1)) > 0.6, errors
        status = _status(probe, lambda v: v.get("rejected_non_finite", 0) >= 1)
        assert status["mode"] == "realtime" and status["failures"] == 0
        assert status["rejected_total"] >= status["rejected_non_finite"] >= 1
        # The command's age when published: at least the telemetry lag it was solved for.
        assert status["command_age_ms"] >= 1e-6 * lag_ns
        assert node.alive()


def test_realtime_solves_the_newest_odometry_after_a_long_solve(ros_env):
    """A solve much longer than the odometry period (the paper's SLSQP, ~0.3-1 s here) leaves a
    queue of odometry behind it (the contract keeps the newest 10): the next solve must be for the
    newest one, not the oldest queued (180 ms old at 50 Hz)."""
    params = {**PARAMS, "use_sim_time": False, "solver": "slsqp", "slsqp_max_iter": 15, "input_timeout_s": 5.0}
    with NodeProcess("mpc_node", ros_env, params=params) as node, Probe(env=ros_env) as probe:
        for topic in (contract.MOTOR_COMMAND, contract.MPC_STATUS):
            probe.listen(topic)
        ref_pub, odom_pub = probe.publisher(contract.TARGET_REFERENCE), probe.publisher(contract.PLATFORM_ODOM)
        _status(probe, lambda v: "waiting" in str(v.get("waiting_for")))
        clock = probe.node.get_clock()
        origin_ns = clock.now().nanoseconds
        end = time.monotonic() + 25.0
        while time.monotonic() < end and len(probe.received(contract.MOTOR_COMMAND)) < 5:
            t_ns = clock.now().nanoseconds
            odom_pub.publish(_odom_msg(t_ns, LINE.at((t_ns - origin_ns) * 1e-9)))
            ref_pub.publish(_reference_msg(t_ns, origin_ns=origin_ns))
            time.sleep(0.02)
        commands = probe.received(contract.MOTOR_COMMAND)
        assert len(commands) >= 5, node.output()[-3000:]
        stamps = np.array([convert.stamp_to_ns(m.header.stamp) for m in commands])
        status = _status(probe, lambda v: v.get("solves", 0) >= 5)
        assert status["solve_time_ms"] > 250.0  # the premise: solves far longer than 20 ms
        assert len(set(stamps.tolist())) == len(stamps)
        # Each solve after the first is for the newest odometry: its age at the solve's start is
        # the transport's, not the ~180 ms of the oldest of 10 queued at 50 Hz.
        ages_ms = [
            convert.status_values(m)["state_age_ms"] for m in probe.received(contract.MPC_STATUS)
            if convert.status_values(m).get("solves", 0) >= 2
        ]
        assert ages_ms and np.median(ages_ms) < 90.0, ages_ms
        assert status["odometry_skipped"] > 0
        assert node.alive()
