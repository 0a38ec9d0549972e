"""Recovery off the control deadline and the online stand-in verdict, without ROS.

- rescue.py: a diverged real-time iterate's step sends the last accepted plan (shifted) and the
  IPOPT rescue runs in the next preparation, after the command is out; "inline" keeps the old
  behaviour (the rescue inside the step).
- standin.py: the quad stops standing in past STAND_IN_ERROR_M of error, stands in again under
  1 m; the report's summary of it.
- governor.py: the reference governor leaves a reference the quad can fly untouched, bounds a
  faster descent node by node and puts a far reference on a 3 m leash.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.governor import (
    DEPTH_ALLOWANCE_M,
    HEADING_ERROR_MAX_RAD,
    LEASH_M,
    ReferenceGovernor,
    stopping_speed_mps,
)
from q2p_mpc_node.rescue import DEFERRED
from q2p_mpc_node.rti import RESCUE
from q2p_mpc_node.solvers import make_solver
from q2p_mpc_node.standin import STAND_IN_ERROR_M, StandInMonitor
from q2p_quad_sim.sim import level_state_from_world_velocity
from q2p_vehicle.params import QuadParams

from q2p_msgs_py import frames

PARAMS = QuadParams()


def _config(**extra) -> MpcConfig:
    return MpcConfig(**{"state_weights": (10.0, 10.0, 10.0) + (0.0,) * 9, "codegen": False, **extra})


def _line_reference(x0, dt_s, nodes, speed_mps=5.0):
    ref = np.tile(x0, (nodes + 1, 1))
    ref[:, 0] = x0[0] + speed_mps * dt_s * np.arange(nodes + 1)
    return ref


class _CountingRescuer:
    """The RTI's IPOPT rescuer, counted (the real solver does the solve)."""

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def reset(self):
        self.inner.reset()

    def set_disturbance(self, disturbance):
        self.inner.set_disturbance(disturbance)

    def set_command_flown(self, command):
        self.inner.set_command_flown(command)

    def solve(self, x0, reference):
        self.calls += 1
        return self.inner.solve(x0, reference)


@pytest.fixture(scope="module")
def built_solver():
    """One RtiSolver for the rescue tests (interpreted CasADi: building it is the slow part)."""
    return make_solver(_config(), PARAMS)


@pytest.fixture
def warm(built_solver):
    """(solver, x0, reference, first solution): warm on a 5 m/s line, its rescuer counted."""
    solver = built_solver
    solver.reset()
    solver.rescues, solver.rescue_mode = 0, "deferred"
    inner = solver.rescuer.inner if isinstance(solver.rescuer, _CountingRescuer) else solver.rescuer
    solver.rescuer = _CountingRescuer(inner)
    solver.__dict__.pop("diverged", None)
    x0 = level_state_from_world_velocity(np.array([0.0, 0.0, -50.0]), 0.0, np.array([5.0, 0.0, 0.0]))
    ref = _line_reference(x0, solver.ocp.dt_s, solver.ocp.N)
    first = solver.solve(x0, ref)
    assert first.success
    return solver, x0, ref, first


def _inject_divergence(solver, times=1):
    real = solver.diverged
    left = [times]

    def diverged(w):
        if left[0] > 0:
            left[0] -= 1
            return "injected divergence"
        return real(w)

    solver.diverged = diverged


def test_deferred_rescue_holds_the_last_plan_and_rescues_after_the_command(warm):
    solver, x0, ref, first = warm
    solver.prepare()
    _inject_divergence(solver)
    held = solver.solve(x0, ref)
    # The command is the last accepted plan one interval on, and no IPOPT solve was waited for.
    assert held.success and held.status.startswith(DEFERRED)
    assert solver.rescuer.calls == 0 and solver.rescues == 0
    np.testing.assert_allclose(held.u_plan[:-1], first.u_plan[1:], atol=1e-9)
    assert solver.last_divergence == "injected divergence"
    # After the command: the preparation runs the rescue; its optimum is the next warm start.
    solver.prepare()
    assert solver.rescuer.calls == 1 and solver.rescues == 1
    nxt = solver.solve(x0, ref)
    assert nxt.success and not nxt.status.startswith((DEFERRED, RESCUE))
    assert solver.rescuer.calls == 1


def test_deferred_rescue_without_a_prepare_runs_first_in_the_next_solve(warm):
    """The in-process loop never calls prepare(): the next solve rescues first (same numbers)."""
    solver, x0, ref, _first = warm
    _inject_divergence(solver)
    assert solver.solve(x0, ref).status.startswith(DEFERRED)
    nxt = solver.solve(x0, ref)
    assert solver.rescuer.calls == 1 and solver.rescues == 1 and nxt.success


def test_inline_rescue_solves_the_step_itself(warm):
    solver, x0, ref, _first = warm
    solver.rescue_mode = "inline"  # as MpcConfig(rti_rescue="inline") sets it
    _inject_divergence(solver)
    rescued = solver.solve(x0, ref)
    assert rescued.status.startswith(RESCUE) and solver.rescuer.calls == 1 and solver.rescues == 1


def test_in_real_time_a_divergence_restarts_cold_from_the_next_state(warm):
    """Real time: no IPOPT solve (0.1-3 s there, of a state long gone when it ends): the plan is
    held and the next step is a cold start from its own state."""
    solver, x0, ref, _first = warm
    solver.realtime = True  # as make_solver(..., realtime=True) builds it for a real-time node
    try:
        solver.prepare()
        _inject_divergence(solver)
        assert solver.solve(x0, ref).status.startswith(DEFERRED)
        solver.prepare()
        assert solver.rescues == 1 and solver.rescuer.calls == 0 and not solver.warm
        assert solver.last_divergence == "injected divergence"
        nxt = solver.solve(x0, ref)
        assert nxt.success and solver.warm and solver.rescuer.calls == 0
    finally:
        solver.realtime = False


def test_rti_rescue_is_checked():
    with pytest.raises(ValueError, match="rti_rescue"):
        MpcConfig(rti_rescue="later")


# --- stand-in ---------------------------------------------------------------------------------
def test_stand_in_drops_past_the_error_bound_and_returns_under_a_metre():
    monitor = StandInMonitor()
    ref = np.zeros(12)
    x = np.zeros(12)
    assert monitor.update(x, ref, 0)["standing_in"] is True
    x[2] = STAND_IN_ERROR_M + 0.1
    s = monitor.update(x, ref, 1_000_000_000)
    assert s["standing_in"] is False and s["stand_in_drops"] == 1
    x[2] = 2.0  # closer, not back
    s = monitor.update(x, ref, 3_000_000_000)
    assert s["standing_in"] is False and s["not_standing_in_s"] == pytest.approx(2.0)
    x[2] = 0.5
    s = monitor.update(x, ref, 4_000_000_000)
    assert s["standing_in"] is True and s["not_standing_in_s"] == 0.0 and s["stand_in_drops"] == 1
    x[0] = float("nan")
    assert monitor.update(x, ref, 5_000_000_000)["standing_in"] is False


def test_report_sums_up_the_stand_in():
    from q2p_bringup.report import RunData, stand_in_report
    from q2p_msgs_py.status import MpcStatus

    from q2p_bringup import metrics

    t = np.arange(6) * 1_000_000_000
    flags = [True, False, False, True, False, False]
    run = RunData(
        platform=metrics.Track.from_samples(t, np.zeros((6, 12))),
        target=metrics.Track.from_samples(t, np.zeros((6, 12))),
        motor_t_ns=t, motor_values=np.zeros((6, 4)), clock_ns=t, clock_recv_ns=t,
        statuses={"mpc": [MpcStatus(solves=k + 1, standing_in=f).values() for k, f in enumerate(flags)]},
        status_stamps_ns={"mpc": t.tolist()},
    )
    rep = stand_in_report(run, 0)
    assert rep["stood_in_at_end"] is False
    assert rep["not_standing_in_intervals_s"] == [[1.0, 3.0], [4.0, None]]


# --- the reference governor -------------------------------------------------------------------
def test_stopping_speed_from_the_thrust_to_weight():
    # 0.9 x 2 g - g = 0.8 g of upward acceleration: from 12.5 m/s the quad stops within 10 m.
    assert stopping_speed_mps(PARAMS) == pytest.approx(math.sqrt(2.0 * 0.8 * PARAMS.gravity_mps2 * 10.0))
    weak = QuadParams(max_thrust_per_motor_n=1.5 * PARAMS.weight_n / 4.0)
    assert stopping_speed_mps(weak) == pytest.approx(math.sqrt(2.0 * 0.35 * PARAMS.gravity_mps2 * 10.0))
    assert stopping_speed_mps(QuadParams(max_thrust_per_motor_n=1.05 * PARAMS.weight_n / 4.0)) == 0.0


def test_governor_leaves_a_flyable_descent_untouched():
    cfg = _config(reference_governor=True)
    governor = ReferenceGovernor(PARAMS, cfg)
    x0 = level_state_from_world_velocity(np.zeros(3), 0.0, np.array([5.0, 0.0, 0.0]))
    ref = _line_reference(x0, cfg.dt_s, cfg.nodes)
    ref[:, 2] += 0.9 * governor.v_stop_mps * cfg.dt_s * np.arange(cfg.nodes + 1)  # descending just slower
    assert governor.shaped(x0, ref, 0) is ref and not governor.engaged
    ref[:, 2] = -30.0  # far above: untouched too
    assert governor.shaped(x0, ref, 0) is ref


def test_governor_bounds_a_dive_node_by_node_keeping_the_rest():
    cfg = _config(reference_governor=True)
    governor = ReferenceGovernor(PARAMS, cfg)
    x0 = level_state_from_world_velocity(np.array([0.0, 0.0, -100.0]), 0.0, np.zeros(3))
    ref = np.tile(x0, (cfg.nodes + 1, 1))
    ref[:, 0] = np.arange(cfg.nodes + 1)
    ref[:, 2] = -100.0 + 2.0 + 20.0 * cfg.dt_s * np.arange(cfg.nodes + 1)  # 2 m below, diving at 20 m/s
    out = governor.shaped(x0, ref, 0)
    assert governor.engaged and governor.status() == {"reference_shaped": True, "shaped_steps": 1}
    floor = -100.0 + DEPTH_ALLOWANCE_M + governor.v_stop_mps * cfg.dt_s * np.arange(cfg.nodes + 1)
    np.testing.assert_allclose(out[:, 2], np.minimum(ref[:, 2], floor))
    np.testing.assert_array_equal(np.delete(out, 2, axis=1), np.delete(ref, 2, axis=1))
    governor.reset()
    assert governor.status()["shaped_steps"] == 0


def test_governor_leash_moves_the_horizon_keeping_its_shape():
    cfg = _config(reference_governor=True, recapture=False)  # the plain leash (recapture: test_mpc_recapture.py)
    governor = ReferenceGovernor(PARAMS, cfg)
    x0 = level_state_from_world_velocity(np.array([0.0, 0.0, -100.0]), 0.0, np.zeros(3))
    ref = _line_reference(x0, cfg.dt_s, cfg.nodes, speed_mps=20.0)
    ref[:, 0] += 30.0  # 30 m north, 40 m east, ahead and flying on
    ref[:, 1] += 40.0
    out = governor.shaped(x0, ref, 0)
    assert governor.engaged
    assert np.hypot(*(out[0, :2] - x0[:2])) == pytest.approx(LEASH_M)
    np.testing.assert_allclose(np.diff(out[:, :2], axis=0), np.diff(ref[:, :2], axis=0))  # same path shape
    np.testing.assert_array_equal(out[:, 2:], ref[:, 2:])  # altitude and the rest untouched


def _yaw_weighted(weight: float = 1.0, **extra):
    weights = list(_config().state_weights)
    weights[frames.YAW] = weight
    return _config(state_weights=weights, **extra)


def test_heading_fade_leaves_a_mild_turn_untouched():
    cfg = _yaw_weighted()
    governor = ReferenceGovernor(PARAMS, cfg)
    assert governor.fades_heading and not governor.bound_position
    x0 = level_state_from_world_velocity(np.zeros(3), 0.3, np.array([18.0, 0.0, 0.0]))
    ref = np.tile(x0, (cfg.nodes + 1, 1))
    ref[:, frames.ROLL] = math.radians(30.0)  # a 30 deg banked turn, yaw rate 0.3 rad/s
    ref[:, frames.YAW] = 0.3 + 0.3 * cfg.dt_s * np.arange(cfg.nodes + 1)
    assert governor.shaped(x0, ref, 0) is ref and not governor.heading_faded
    # The yaw unweighted (the profile's): no heading fade at all.
    assert not ReferenceGovernor(PARAMS, _config()).fades_heading


def test_heading_fade_holds_the_heading_through_a_knife_edge():
    """The aircraft's yaw swings while it is past 60 deg of bank: the quad is asked to hold its
    heading there; the yaw increments of the mild nodes before it are passed on as they are."""
    cfg = _yaw_weighted()
    governor = ReferenceGovernor(PARAMS, cfg)
    x0 = level_state_from_world_velocity(np.zeros(3), 0.0, np.array([18.0, 0.0, 0.0]))
    n = cfg.nodes + 1
    ref = np.tile(x0, (n, 1))
    ref[:, frames.ROLL] = np.where(np.arange(n) < 5, 0.0, math.radians(85.0))
    ref[:, frames.YAW] = np.linspace(0.0, 3.0, n)  # 3 rad over the horizon: the Euler yaw swinging
    out = governor.shaped(x0, ref, 0)
    assert governor.heading_faded and governor.status()["heading_faded_steps"] == 1
    np.testing.assert_allclose(out[:5, frames.YAW], ref[:5, frames.YAW])
    np.testing.assert_allclose(out[5:, frames.YAW], ref[4, frames.YAW])  # held from the knife-edge on
    np.testing.assert_array_equal(np.delete(out, frames.YAW, axis=1), np.delete(ref, frames.YAW, axis=1))


def test_heading_error_the_quad_is_shown_is_bounded():
    cfg = _yaw_weighted()
    governor = ReferenceGovernor(PARAMS, cfg)
    x0 = level_state_from_world_velocity(np.zeros(3), 0.0, np.zeros(3))
    ref = np.tile(x0, (cfg.nodes + 1, 1))
    ref[:, frames.YAW] = math.radians(170.0)  # the aircraft pointing the other way
    out = governor.shaped(x0, ref, 0)
    np.testing.assert_allclose(out[:, frames.YAW], HEADING_ERROR_MAX_RAD)


def test_chatter_watch_fires_on_bang_bang_not_on_a_saturated_plan():
    from q2p_mpc_node.rescue import CHATTER_STEPS, ChatterWatch

    watch = ChatterWatch()
    full = np.ones(4)
    assert all(watch.update(full) == "" for _ in range(20))  # at the bound for long: not chatter
    watch.reset()
    lo, hi = np.array([0.0, 0.5, 0.5, 0.5]), np.array([1.0, 0.5, 0.5, 0.5])
    reasons = [watch.update(u) for u in (lo, hi, lo, hi)]
    assert reasons[:CHATTER_STEPS] == [""] * CHATTER_STEPS and "chatter" in reasons[CHATTER_STEPS]
    assert watch.update(lo) == ""  # reset after it fired
