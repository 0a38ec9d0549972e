"""The first control's change bound (max_command_rate_per_s over command_period_s):
every solver keeps u_0 within the step of the command flown now (a box on u_0, from the problem's
command parameter); off (0) the problem is the one before. mpc_node and the in-process loop take the
period from control_rate_hz. On the loop, the envelope cell that chattered most (3.5 % of its steps
with a motor jumping across the range) chatters under 1 %."""

import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.ocp import Ocp
from q2p_mpc_node.solvers import make_solver
from q2p_vehicle.params import QuadParams
from vehicle_states import climb_reference, hover_state

from q2p_bringup import envelope

VEHICLE = QuadParams()
WEIGHTS = (10.0,) * 3 + (0.0,) * 9
STEP = 0.1
RATE = {"max_command_rate_per_s": 5.0, "command_period_s": 0.02}  # 0.1 per command




@pytest.mark.parametrize("name", ["max_command_rate_per_s", "command_period_s"])
@pytest.mark.parametrize("bad", [-0.5, float("nan"), float("inf")])
def test_a_bad_value_is_refused_by_name(name, bad):
    with pytest.raises(ValueError, match=name):
        MpcConfig(**{name: bad})


def test_the_step_is_the_rate_over_the_period_to_the_next_command():
    assert MpcConfig().max_command_step is None  # default: no bound
    assert MpcConfig(**RATE).max_command_step == pytest.approx(STEP)
    # No period: the shooting interval (T/N = 0.05 s), the closed loop's default control period.
    assert MpcConfig(max_command_rate_per_s=5.0).max_command_step == pytest.approx(0.25)
    assert MpcConfig(max_command_rate_per_s=25.0).max_command_step is None  # 1.25: binds nothing
    # What mpc_node and the in-process loop solve: the period of their control_rate_hz, unless set.
    node = MpcConfig.from_node_values({"max_command_rate_per_s": 25.0, "control_rate_hz": 50.0})
    assert node.command_period_s == pytest.approx(0.02) and node.max_command_step == pytest.approx(0.5)
    assert MpcConfig.from_node_values({"max_command_rate_per_s": 25.0}).command_period_s == pytest.approx(0.02)
    kept = MpcConfig.from_node_values({"max_command_rate_per_s": 25.0, "command_period_s": 0.01, "control_rate_hz": 50.0})
    assert kept.max_command_step == pytest.approx(0.25)


def test_off_the_problem_is_the_one_before():
    ocp = Ocp(MpcConfig(codegen=False), VEHICLE)
    assert ocp.nc == 0 and not ocp.bounds_first_change
    on = Ocp(MpcConfig(**RATE, codegen=False), VEHICLE)
    assert on.nc == 4 and on.bounds_first_change  # the command flown is a parameter now
    # The bound alone adds no cost term: the tracking residual is the same size.
    assert on.tracking_sym.numel() == ocp.tracking_sym.numel()


def test_the_bounds_are_the_motor_range_within_the_step_of_the_command():
    ocp = Ocp(MpcConfig(max_command_rate_per_s=15.0, command_period_s=0.02, codegen=False), VEHICLE)
    lbw, ubw = ocp.bounds(hover_state(), [0.1, 0.5, 0.9, 1.0])
    np.testing.assert_allclose(lbw[ocp.u_index[0]], [0.0, 0.2, 0.6, 0.7])
    np.testing.assert_allclose(ubw[ocp.u_index[0]], [0.4, 0.8, 1.0, 1.0])
    assert np.all(lbw[ocp.u_index[1:]] == 0.0) and np.all(ubw[ocp.u_index[1:]] == 1.0)  # stage 0 only
    lbw, ubw = ocp.bounds(hover_state())  # no command flown yet: hover
    np.testing.assert_allclose(lbw[ocp.u_index[0]], ocp.u_hover - 0.3)


SOLVERS = [
    ("rti", {"qp_direct": True}),
    ("rti", {"qp_direct": False}),
    ("ipopt", {}),
    ("slsqp", {"slsqp_backend": "numpy_fd", "slsqp_max_iter": 30}),
    ("slsqp", {"slsqp_backend": "casadi_exact", "slsqp_max_iter": 30}),
]


@pytest.mark.parametrize("solver,options", SOLVERS, ids=[f"{s}-{'-'.join(map(str, o.values()))}" for s, o in SOLVERS])
@pytest.mark.parametrize("command_flown", [None, [0.9, 0.2, 0.9, 0.2]])
def test_every_solver_keeps_the_first_control_within_the_step(solver, options, command_flown):
    cfg = MpcConfig(state_weights=WEIGHTS, **RATE, solver=solver, rti_iterations=50,
                    codegen=False, **options)
    s = make_solver(cfg, VEHICLE)
    x0 = hover_state()
    s.set_command_flown(command_flown)
    solution = s.solve(x0, climb_reference(s.ocp, x0))
    assert solution.success, solution.status
    change = solution.u_plan[0] - s.command_flown
    assert np.all(np.abs(change) <= STEP + 1e-6), change
    # The climb wants more thrust than the bound gives: the bound is what holds it.
    assert np.max(change) == pytest.approx(STEP, abs=1e-4)


def test_the_rti_and_ipopt_agree_with_the_bound_active():
    plans = {}
    for solver in ("rti", "ipopt"):
        cfg = MpcConfig(state_weights=WEIGHTS, **RATE, command_change_weight=2.0, solver=solver,
                        rti_iterations=50, codegen=False)
        s = make_solver(cfg, VEHICLE)
        x0 = hover_state()
        s.set_command_flown([0.6, 0.4, 0.6, 0.4])
        plans[solver] = s.solve(x0, climb_reference(s.ocp, x0)).u_plan
    np.testing.assert_allclose(plans["rti"], plans["ipopt"], atol=2e-4)


class _CellThroughItsChatter(envelope.Cell):
    """The cell, its run cut 2.5 s before make envelope's (8 s after the pulse): without the bound
    its motors jump between 5.6 and 7.9 s (measured, 13 steps), with it at 7.5, 8.0 and 9.8 s; the
    tail after 8.5 s only dilutes both fractions."""

    @property
    def run_s(self) -> float:
        return self.pulse_end_s + 5.5


def test_the_envelope_cell_that_chattered_most_no_longer_does():
    """Elevator 100 % for 1 s at thrust-to-weight 3 (sim profile: 25 /s, 0.5 per command): 3.5 % of
    its steps had a motor jumping across [0.05, 0.95] with the command change cost alone, 0.55 %
    with the bound (make envelope). Here to 8.5 s: 3.1 % and 0.5 % (measured)."""
    cell = _CellThroughItsChatter("elevator", 1.0, 1.0, 3.0)
    row = envelope.run_cell(cell)
    assert row["verdict"] == "held"
    assert row["chatter_fraction"] < 0.01, row
    without = envelope.run_cell(cell, extra={"mpc": {"max_command_rate_per_s": 0.0}})
    assert without["chatter_fraction"] > 0.02, without  # the test can fail: the bound is what does it
