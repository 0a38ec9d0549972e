"""quad_sim_node as its own process, over topics: lock-step clock ownership, hover, NaN rejection,
late commands (follow the plan, then hold), engagement at the target, parameter errors.

Where the node's output is compared with an expectation, the expectation is computed here with the
same core (QuadSim + PlanFollower), so the test checks the node's wiring (conversions, plan timing,
ticks) exactly; the physics itself is checked in test_quad_dynamics.py and by the hover figure.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from q2p_quad_sim.plan import PlanFollower
from q2p_quad_sim.sim import QuadSim, integrate_plan
from q2p_runtime.node_utils import call_service
from q2p_vehicle.params import QuadParams
from ros_harness import NodeProcess, Probe

from q2p_msgs_py import contract, convert, frames
from q2p_vehicle import dynamics

pytestmark = pytest.mark.ros

PARAMS = QuadParams()
HOVER = dynamics.hover_command(PARAMS)
TICK_NS = 20_000_000
DT_NS = 5_000_000
SPAWN_ENU = [3.0, -4.0, 50.0]


def _command(stamp_ns, times_s, values):
    return convert.controls_to_joint_trajectory(times_s, np.asarray(values), contract.MOTOR_JOINTS, stamp_ns)


def _spawn_ned():
    x = np.zeros(12)
    x[0:3] = frames.enu_to_ned_position(SPAWN_ENU)
    x[8] = math.pi / 2  # initial_yaw_enu_rad 0 = facing east
    return x


def _node(ros_env, **params):
    base = {"initial_position_enu_m": SPAWN_ENU, "startup_timeout_s": 30.0}
    base.update(params)
    return NodeProcess("quad_sim_node", ros_env, params=base)


def _status(probe):
    msgs = probe.received(contract.PLATFORM_STATUS)
    return convert.status_values(msgs[-1]) if msgs else {}


def _wait_status(probe, predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        values = _status(probe)
        if values and predicate(values):
            return values
        time.sleep(0.05)
    raise TimeoutError(f"status never matched; last {_status(probe)}")


def _odom_by_stamp(probe):
    out = {}
    for msg in probe.received(contract.PLATFORM_ODOM):
        x, stamp_ns = convert.state_ned_from_odometry(msg)
        out[stamp_ns] = x
    return out


class _Responder:
    """Plays the MPC of docs/lockstep.md: on odom t_k, publish the motor command stamped t_k (from
    `plan_for(t_k)`, or nothing when it returns None)."""

    def __init__(self, probe, plan_for, max_ticks):
        self._pub = probe.publisher(contract.MOTOR_COMMAND)
        self._plan_for = plan_for
        self._max_ticks = max_ticks
        self.done = threading.Event()
        probe.node.create_subscription(
            contract.PLATFORM_ODOM.msg_type,
            contract.PLATFORM_ODOM.name,
            self.on_odom,
            contract.PLATFORM_ODOM.qos.to_ros(),
        )

    def on_odom(self, msg):
        t_ns = convert.stamp_to_ns(msg.header.stamp)
        if t_ns // TICK_NS >= self._max_ticks:
            self.done.set()
            return
        # A repeated t_0 is answered again: the protocol's re-send request (a first answer may
        # have gone out before this publisher was matched).
        command = self._plan_for(t_ns)
        if command is not None:
            self._pub.publish(command)


def test_lockstep_hover_clock_ticks_and_odom_stamps(ros_env):
    """Lock-step as clock owner: /clock t_0 re-sent every 0.5 s until the first command, then one
    tick per command, odom stamped with the clock; 10 s of hover commands hold position to 1 mm."""
    ticks = 500  # 10 s
    # use_sim_time as the launcher sets it on every node (the clock owner then hears its own /clock).
    with _node(ros_env, lockstep=True, lockstep_timeout_s=5.0, use_sim_time=True) as node, Probe("quad_probe_hover", env=ros_env) as probe:
        for topic in (contract.CLOCK, contract.PLATFORM_ODOM, contract.PLATFORM_STATUS):
            probe.listen(topic)
        # Before any command: t_0 repeated (start-up/discovery), time does not advance.
        probe.wait_for(contract.CLOCK, count=3, timeout_s=20.0)
        assert {convert.stamp_to_ns(m.clock) for m in probe.received(contract.CLOCK)} == {0}
        responder = _Responder(probe, lambda t_ns: _command(t_ns, [0.0, 0.5, 1.0], [HOVER] * 3), ticks)
        # The responder answers from now on; nudge it with the t_0 already received.
        started = time.monotonic()
        responder.on_odom(probe.received(contract.PLATFORM_ODOM)[-1])
        assert responder.done.wait(60.0), node.output()[-2000:]
        print(f"lock-step: {ticks} ticks in {time.monotonic() - started:.2f} s wall (figure, not asserted)")
        status = _wait_status(probe, lambda v: v["tick"] >= ticks)
        assert node.alive(), node.output()[-2000:]
        output = node.output()

    clocks = [convert.stamp_to_ns(m.clock) for m in probe.received(contract.CLOCK)]
    # t_0 repeated during start-up, then strictly one tick at a time.
    distinct = [c for i, c in enumerate(clocks) if i == 0 or c != clocks[i - 1]]
    assert distinct[: ticks + 1] == [k * TICK_NS for k in range(ticks + 1)]
    assert all(b - a in (0, TICK_NS) for a, b in zip(clocks, clocks[1:], strict=False))
    odom_stamps = [convert.stamp_to_ns(m.header.stamp) for m in probe.received(contract.PLATFORM_ODOM)]
    assert odom_stamps == clocks[: len(odom_stamps)]  # each odom stamped with the clock just sent
    states = _odom_by_stamp(probe)
    x0 = _spawn_ned()
    drift_m = max(np.max(np.abs(states[k * TICK_NS][0:3] - x0[0:3])) for k in range(ticks + 1))
    print(f"hover drift over {ticks * TICK_NS * 1e-9:.0f} s: {drift_m:.3e} m")
    assert drift_m < 1e-3
    # A miss is a command 5 s late: its tick and the node's log say which side lost what.
    assert status["deadline_misses"] == 0 and status["late_commands"] == 0, (status, output[-3000:])
    assert status["rejected_total"] == 0 and status["lockstep"] is True and status["motor_lag"] is False


def test_lockstep_held_start_waits_for_its_release(ros_env):
    """lockstep_start_held: no tick until the parameter is set false at run time (the launcher's
    release once its recorder is matched), then t_0."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    with _node(ros_env, lockstep=True, lockstep_start_held=True) as node, Probe("quad_probe_held", env=ros_env) as probe:
        probe.listen(contract.CLOCK)
        probe.listen(contract.PLATFORM_STATUS)
        _wait_status(probe, lambda v: True, timeout_s=30.0)  # up and publishing its status
        time.sleep(1.5)  # more than the 0.5 s t_0 re-send period
        assert probe.received(contract.CLOCK) == [], "a held clock owner ticked"
        value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=False)
        response = call_service(probe.node, SetParameters, "/quad_sim/set_parameters",
                                SetParameters.Request(parameters=[Parameter(name="lockstep_start_held", value=value)]), 10.0)
        assert response is not None and response.results[0].successful
        probe.wait_for(contract.CLOCK, count=1, timeout_s=10.0)
        assert convert.stamp_to_ns(probe.received(contract.CLOCK)[0].clock) == 0
        assert node.alive(), node.output()[-2000:]


def _expected_states(x0, plans_by_stamp, ticks, motor_lag=False):
    """The core's states at ticks 0..ticks when the plan stamped s is taken at tick s (the same
    core as the node: QuadSim + PlanFollower + integrate_plan)."""
    sim = QuadSim(PARAMS, x0_ned=x0, motor_lag=motor_lag)
    follower = PlanFollower(HOVER)
    states = {0: sim.state}
    for k in range(ticks):
        t_ns = k * TICK_NS
        if t_ns in plans_by_stamp:
            follower.accept(t_ns, *plans_by_stamp[t_ns])
        integrate_plan(sim, follower.command_at, t_ns, t_ns + TICK_NS, DT_NS)
        states[t_ns + TICK_NS] = sim.state
    return states


PLAN_TIMES_S = [0.0, 0.02, 0.04, 0.06, 0.08]
# A plan whose points differ, so following it (and then holding its last point) is visible.
PLAN_VALUES = np.array(
    [
        HOVER + 0.10,
        HOVER + [0.05, 0.0, 0.05, 0.0],  # front pair up: pitch up
        HOVER - 0.05,
        HOVER + [0.0, 0.04, 0.04, 0.0],  # left pair up: roll right
        HOVER + [0.02, 0.02, 0.0, 0.0],  # CCW pair up: yaw right, held past the end
    ]
)


def test_nan_rejected_late_command_follows_plan_then_holds(ros_env):
    """Tick 0 gets a good plan; tick 1 a NaN command (rejected, the plan kept); from then on no
    command arrives in time: each tick is a deadline miss and the sim follows the plan, then holds
    its last point. The odometry equals the core's integration of exactly that, motor lag on."""
    ticks = 12
    nan_values = PLAN_VALUES.copy()
    nan_values[2, 1] = float("nan")

    def plan_for(t_ns):
        if t_ns == 0:
            return _command(0, PLAN_TIMES_S, PLAN_VALUES)
        if t_ns == TICK_NS:
            return _command(TICK_NS, PLAN_TIMES_S, nan_values)
        return None

    with _node(ros_env, lockstep=True, lockstep_timeout_s=0.05, motor_lag=True) as node, Probe("quad_probe_late", env=ros_env) as probe:
        for topic in (contract.CLOCK, contract.PLATFORM_ODOM, contract.PLATFORM_STATUS):
            probe.listen(topic)
        responder = _Responder(probe, plan_for, ticks)
        assert responder.done.wait(30.0), node.output()[-2000:]
        status = _wait_status(probe, lambda v: v["tick"] >= ticks)
        assert node.alive(), node.output()[-2000:]

    assert status["rejected_non_finite"] == 1 and status["rejected_total"] == 1
    assert status["motor_lag"] is True and status["motor_lag_s"] == pytest.approx(1 / 30)
    assert status["plan_stamp_ns"] == 0  # the good plan of tick 0 is the one held
    assert status["deadline_misses"] >= ticks - 1 and status["late_commands"] == status["deadline_misses"]
    assert status["holding_last_point"] is True and status["past_plan_end_steps"] > 0
    assert "rejected motor command" in node.output()  # logged once, naming the field
    assert "points[2].positions[1]" in node.output()
    states = _odom_by_stamp(probe)
    expected = _expected_states(_spawn_ned(), {0: (PLAN_TIMES_S, PLAN_VALUES)}, ticks, motor_lag=True)
    no_lag = _expected_states(_spawn_ned(), {0: (PLAN_TIMES_S, PLAN_VALUES)}, ticks)
    assert not np.allclose(no_lag[ticks * TICK_NS], expected[ticks * TICK_NS], atol=1e-6)  # lag visible
    for k in range(ticks + 1):
        assert np.allclose(states[k * TICK_NS], expected[k * TICK_NS], atol=1e-9), k
    # Following the plan changed attitude; holding the last (CCW-heavy) point yaws right.
    final = states[ticks * TICK_NS]
    assert final[11] > 0.0 and abs(final[8] - math.pi / 2) > 1e-4


def test_realtime_late_command_follows_plan_then_holds(ros_env):
    """Real time: one plan (hover, climb for 0.3 s, then hover) and nothing after it. The sim climbs
    for the plan's climb, then holds its last point (hover): the vertical speed reached stays, as
    drag lets it decay only slowly, and the missing commands are counted late."""
    lead_s, climb_s = 0.2, 0.3
    with _node(ros_env, odom_rate_hz=100.0) as node, Probe("quad_probe_rt", env=ros_env) as probe:
        for topic in (contract.PLATFORM_ODOM, contract.PLATFORM_STATUS):
            probe.listen(topic)
        probe.wait_for(contract.PLATFORM_ODOM, count=5, timeout_s=20.0)
        pub = probe.publisher(contract.MOTOR_COMMAND, matched=1)
        # The sim flies from the command's arrival, holding the plan's first point before its
        # stamp: a hover lead of 0.2 s makes the climb exactly 0.3 s of sim time however late
        # (up to the lead) the command arrives.
        latest = probe.received(contract.PLATFORM_ODOM)[-1]
        stamp_ns = convert.stamp_to_ns(latest.header.stamp)
        pub.publish(_command(stamp_ns, [0.0, lead_s, lead_s + climb_s], [HOVER, HOVER + 0.2, HOVER]))
        stamp_ns += round(lead_s * 1e9)  # the climb's start: the windows below count from it
        end_ns = stamp_ns + 1_500_000_000
        probe.wait_for(
            contract.PLATFORM_ODOM,
            timeout_s=10.0,
            predicate=lambda m: convert.stamp_to_ns(m.header.stamp) > end_ns,
        )
        status = _wait_status(probe, lambda v: v["late_commands"] > 20)
        assert node.alive()
    samples = sorted(_odom_by_stamp(probe).items())
    v_up = {t: -frames.velocity_world_from_state_ned(x)[2] for t, x in samples}
    # The climb: thrust excess 0.2 * 4 * T_max = 7.85 N on 2 kg, about 0.3 s of it.
    expected_sim = QuadSim(PARAMS)
    for _ in range(int(climb_s / 0.005)):
        expected_sim.step(HOVER + 0.2, 0.005)
    v_after_climb = -expected_sim.state[5]
    after = [v for t, v in v_up.items() if stamp_ns + 400_000_000 <= t <= stamp_ns + 500_000_000]
    assert after and all(abs(v - v_after_climb) < 0.15 * v_after_climb for v in after), (after, v_after_climb)
    late = [v for t, v in v_up.items() if t >= stamp_ns + 1_400_000_000]
    # Holding hover past the end: vertical drag 0.6/2 = 0.3 1/s decays it by e^-0.3 per second, no more.
    assert late and all(0.4 * v_after_climb < v < v_after_climb for v in late)
    assert status["commands_accepted"] == 1 and status["holding_last_point"] is True


def test_engage_from_target_spawns_at_its_position_heading_and_velocity(ros_env):
    target = np.zeros(12)
    target[0:3] = [120.0, -35.0, -80.0]
    target[3:6] = [18.0, 0.5, 1.2]  # body FRD, pitched and banked
    target[6:9] = [0.3, 0.08, math.radians(-130.0)]
    target[9:12] = [0.1, 0.05, -0.2]
    with _node(ros_env, lockstep=True, engage_from_target=True) as node, Probe("quad_probe_engage", env=ros_env) as probe:
        probe.listen(contract.PLATFORM_ODOM)
        pub = probe.publisher(contract.TARGET_ODOM)
        msg = convert.odometry_from_state_ned(target, 0, contract.TARGET_BODY_FRAME)
        deadline = time.monotonic() + 20.0
        while not probe.received(contract.PLATFORM_ODOM) and time.monotonic() < deadline:
            pub.publish(msg)  # as the target does every 0.2 s until the first tick
            time.sleep(0.2)
        odom = probe.wait_for(contract.PLATFORM_ODOM, timeout_s=1.0)[0]
        assert node.alive(), node.output()[-2000:]
    x, stamp_ns = convert.state_ned_from_odometry(odom)
    assert stamp_ns == 0
    assert np.allclose(x[0:3], target[0:3], atol=1e-9)
    assert abs(float(frames.wrap_angle_rad(x[8] - target[8]))) < 1e-9
    assert abs(x[6]) < 1e-9 and abs(x[7]) < 1e-9 and np.allclose(x[9:12], 0.0)
    assert np.allclose(
        frames.velocity_world_from_state_ned(x), frames.velocity_world_from_state_ned(target), atol=1e-9
    )


def test_realtime_platform_is_carried_with_the_target_until_the_first_command(ros_env):
    """In real time nothing integrates before the controller is live: the platform follows the
    target's odometry (engagement re-applied) and starts flying at the first motor command."""
    first, second = np.zeros(12), np.zeros(12)
    first[0:3], second[0:3] = [10.0, 0.0, -100.0], [40.0, 5.0, -102.0]
    first[3] = second[3] = 18.0
    with _node(ros_env, engage_from_target=True) as node, Probe("quad_probe_carry", env=ros_env) as probe:
        probe.listen(contract.PLATFORM_ODOM)
        pub = probe.publisher(contract.TARGET_ODOM)

        def carried_to(x_target):
            msg = convert.odometry_from_state_ned(x_target, 0, contract.TARGET_BODY_FRAME)
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline:
                pub.publish(msg)
                time.sleep(0.1)
                latest = probe.received(contract.PLATFORM_ODOM)[-1:]
                if latest and np.allclose(convert.state_ned_from_odometry(latest[0])[0][0:3], x_target[0:3]):
                    return True
            return False

        assert carried_to(first), node.output()[-2000:]
        assert carried_to(second), node.output()[-2000:]
        pub_cmd = probe.publisher(contract.MOTOR_COMMAND, matched=1)
        stamp_ns = probe.node.get_clock().now().nanoseconds
        pub_cmd.publish(_command(stamp_ns, [0.0], [HOVER]))
        time.sleep(1.0)
        pub.publish(convert.odometry_from_state_ned(first, 0, contract.TARGET_BODY_FRAME))  # ignored now
        time.sleep(0.5)
        x, _ = convert.state_ned_from_odometry(probe.received(contract.PLATFORM_ODOM)[-1])
        assert node.alive(), node.output()[-2000:]
    # Flying from the second spawn at 18 m/s north for ~1.5 s, not back at the first.
    assert x[0] > second[0] + 10.0, x[0:3]


def test_realtime_platform_held_at_a_still_target_flies_from_the_first_commands_stamp(ros_env):
    """A held target (a flight-log replay waiting for the controller, its odometry re-sent with its
    engagement stamp) starts at the first motor command's stamp; the platform, held at it, must fly
    from that stamp too, not from when the command arrived (docs/lockstep.md, "Real time")."""
    start = np.zeros(12)
    start[0:3], start[3] = [10.0, 0.0, -100.0], 18.0
    with _node(ros_env, engage_from_target=True, linear_drag_n_per_mps=[0.0, 0.0, 0.0]) as node, \
            Probe("quad_probe_held", env=ros_env) as probe:
        probe.listen(contract.PLATFORM_ODOM)
        pub = probe.publisher(contract.TARGET_ODOM)
        held = convert.odometry_from_state_ned(start, probe.node.get_clock().now().nanoseconds, contract.TARGET_BODY_FRAME)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not probe.received(contract.PLATFORM_ODOM):
            pub.publish(held)
            time.sleep(0.1)
        assert probe.received(contract.PLATFORM_ODOM), node.output()[-2000:]
        # A command stamped 300 ms ago (its state: the held one): 5.4 m of flight already due.
        motor_pub = probe.publisher(contract.MOTOR_COMMAND, matched=1)
        sent_ns = probe.node.get_clock().now().nanoseconds
        stamp_ns = sent_ns - 300_000_000
        motor_pub.publish(_command(stamp_ns, [0.0], [HOVER]))
        time.sleep(0.5)
        assert node.alive(), node.output()[-2000:]
    odometry = [convert.state_ned_from_odometry(m) for m in probe.received(contract.PLATFORM_ODOM)]
    # Held (exactly the start) until the command arrived, then flying.
    moved = [abs(x[0] - start[0]) > 1e-9 for x, _ in odometry]
    first = moved.index(True)
    assert all(moved[first:]) and first > 0
    # Integrated from the stamp in sim_dt steps up to the node's now (>= sent): the step that
    # lands exactly on sent_ns (stamp + 300 ms) is the earliest the first flown odometry can be.
    assert convert.stamp_to_ns(probe.received(contract.PLATFORM_ODOM)[first].header.stamp) >= sent_ns
    for x, t_ns in odometry[first:]:
        # Level at hover thrust without drag: 18 m/s north from the stamp on.
        assert x[0] - start[0] == pytest.approx(18.0 * (t_ns - stamp_ns) * 1e-9, abs=0.05), (x[0], t_ns - stamp_ns)
    assert "controller live: flying from" in node.output()


def test_realtime_a_command_applies_when_it_arrives_not_from_its_stamp(ros_env):
    """A vehicle takes a command when it arrives: what it flew until then was the last plan. A
    full-thrust command stamped 300 ms before it is sent must not fly those 300 ms retroactively
    (that would be 2.9 m/s of climb already at arrival, T/W 2: 1 g up)."""
    g = PARAMS.gravity_mps2
    with _node(ros_env, linear_drag_n_per_mps=[0.0, 0.0, 0.0]) as node, Probe("quad_probe_arrival", env=ros_env) as probe:
        probe.listen(contract.PLATFORM_ODOM)
        motor_pub = probe.publisher(contract.MOTOR_COMMAND, matched=1)
        now_ns = probe.node.get_clock().now().nanoseconds
        motor_pub.publish(_command(now_ns, [0.0, 10.0], [HOVER, HOVER]))  # live: hover for 10 s
        time.sleep(0.5)
        sent_ns = probe.node.get_clock().now().nanoseconds
        motor_pub.publish(_command(sent_ns - 300_000_000, [0.0, 5.0], [np.ones(4), np.ones(4)]))
        time.sleep(0.5)
        assert node.alive(), node.output()[-2000:]
    odometry = [convert.state_ned_from_odometry(m) for m in probe.received(contract.PLATFORM_ODOM)]
    flying = [(x, t_ns) for x, t_ns in odometry if t_ns >= sent_ns - 300_000_000]
    climbing = [(x, t_ns) for x, t_ns in flying if -x[frames.VEL_W] > 0.05]
    assert climbing, "the full-thrust command never flew"
    for x, t_ns in flying:
        v_up_mps = -x[frames.VEL_W]
        # No faster than 1 g from when it was sent (it arrives after; 2 ms for rounding). Taken on
        # the next odometry step instead, it also flew back to the step before: up to 20 ms more.
        assert v_up_mps <= g * max(0.0, (t_ns - sent_ns) * 1e-9 + 0.002), (v_up_mps, (t_ns - sent_ns) * 1e-9)
    x_last, t_last = flying[-1]
    assert -x_last[frames.VEL_W] == pytest.approx(g * (t_last - sent_ns) * 1e-9, abs=0.3)


def test_bad_parameter_exits_naming_it(ros_env):
    node = _node(ros_env, integrator="euler")
    node.proc.wait(20.0)
    assert node.proc.returncode == 2
    assert "integrator" in node.output()
    node.stop()
    node = _node(ros_env, tick_period_s=0.02, sim_dt_s=0.003)
    node.proc.wait(20.0)
    assert node.proc.returncode == 2 and "tick_period_s" in node.output()
    node.stop()
