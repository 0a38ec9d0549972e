"""Every fault path of the controller gives a finite command within [0, 1]."""

from __future__ import annotations

import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import HOVER, SHIFTED_PLAN, SafeController
from q2p_mpc_node.ocp import Ocp
from q2p_mpc_node.rti import RtiSolver
from q2p_mpc_node.solution import MpcSolution, Solver
from q2p_mpc_node.solvers import shared_ocp
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references

PARAMS = QuadParams()
CONFIG = MpcConfig(codegen=False)
LINE = references.straight_line()


class ScriptedSolver(Solver):
    """Returns what the test scripts: a plan, a failure, NaNs, out-of-range values, or raises."""

    def __init__(self, ocp):
        super().__init__(ocp)
        self.script = []
        self.resets = 0
        self.calls = 0

    def reset(self):
        self.resets += 1

    def solve(self, x0_ned, reference_ned):
        self.calls += 1
        action = self.script.pop(0)
        if action == "raise":
            raise RuntimeError("solver crashed")
        n, nu = self.ocp.N, self.ocp.nu
        u = np.linspace(0.2, 0.8, n)[:, None] * np.ones((1, nu))
        x = np.tile(x0_ned, (n + 1, 1))
        ok = True
        if action == "fail":
            ok = False
        elif action == "nan":
            u[3, 1] = np.nan
        elif action == "inf_state":
            x[5, 0] = np.inf
        elif action == "out_of_range":
            u[0, 0] = 1.5
        return MpcSolution(u, x, 1e-4, 1, action, 1.0, ok)


@pytest.fixture
def scripted():
    ocp = Ocp(CONFIG, PARAMS)
    solver = ScriptedSolver(ocp)
    return solver, SafeController(solver)


def _inputs(t_s=0.0):
    return LINE.at(t_s), LINE.horizon(t_s, CONFIG.nodes, CONFIG.dt_s)


def _assert_safe(solution):
    assert solution.u_plan.shape == (CONFIG.nodes, 4)
    assert np.all(np.isfinite(solution.u_plan))
    assert np.all((solution.u_plan >= 0.0) & (solution.u_plan <= 1.0))


@pytest.mark.parametrize("fault", ["fail", "nan", "inf_state", "out_of_range", "raise"])
def test_fault_after_a_good_plan_uses_the_shifted_plan(scripted, fault):
    solver, controller = scripted
    solver.script = ["ok", fault]
    good = controller.step(*_inputs())
    assert good.fallback == ""
    fallback = controller.step(*_inputs(CONFIG.dt_s))
    _assert_safe(fallback)
    assert fallback.fallback == SHIFTED_PLAN
    np.testing.assert_array_equal(fallback.u_plan[:-1], good.u_plan[1:])  # one step later
    np.testing.assert_array_equal(fallback.u_plan[-1], good.u_plan[-1])  # last point held
    assert controller.fallbacks[SHIFTED_PLAN] == 1 and controller.failures == 1
    # A plan the solver called good but is not: its warm start is dropped.
    assert solver.resets == (1 if fault in ("nan", "inf_state", "out_of_range") else 0)


@pytest.mark.parametrize("fault", ["fail", "nan", "raise"])
def test_fault_without_a_previous_plan_gives_hover(scripted, fault):
    solver, controller = scripted
    solver.script = [fault]
    solution = controller.step(*_inputs())
    _assert_safe(solution)
    assert solution.fallback == HOVER
    np.testing.assert_allclose(solution.u_plan, PARAMS.hover_fraction)


def test_shifted_plan_runs_out_then_hover(scripted):
    solver, controller = scripted
    solver.script = ["ok"] + ["fail"] * CONFIG.nodes
    controller.step(*_inputs())
    kinds = [controller.step(*_inputs()).fallback for _ in range(CONFIG.nodes)]
    assert kinds[: CONFIG.nodes - 1] == [SHIFTED_PLAN] * (CONFIG.nodes - 1)
    assert kinds[-1] == HOVER


@pytest.mark.parametrize("bad", ["state", "reference"])
def test_non_finite_input_never_reaches_the_solver(scripted, bad):
    solver, controller = scripted
    x0, reference = _inputs()
    if bad == "state":
        x0 = x0.copy()
        x0[4] = np.nan
    else:
        reference = reference.copy()
        reference[7, 2] = np.inf
    solution = controller.step(x0, reference)
    assert solver.calls == 0
    _assert_safe(solution)
    assert solution.fallback == HOVER
    assert "non-finite" in controller.last_error


def test_real_rti_qp_failure_falls_back_and_recovers():
    """A real solver fault: the RTI's QP solver is made to fail (iteration cap of 1 on a hard
    problem); the controller falls back, and with the cap lifted it recovers on its own. The
    problem's built functions are the process's (shared_ocp, as make_solver's): the cap is the
    solver's own QP backend's."""
    ocp = shared_ocp(CONFIG, PARAMS)
    rti = RtiSolver(ocp)
    controller = SafeController(rti)
    x0, reference = _inputs()
    good = controller.step(x0, reference)
    assert good.fallback == ""
    backend = rti.backend
    if hasattr(backend, "set_iter_max"):  # HPIPM through its C API (qp_backend.HpipmBackend)
        backend.set_iter_max(1)
    else:  # CasADi's conic interface
        import casadi as ca

        healthy_qp = backend.qp
        backend.qp = ca.conic(
            "capped", "hpipm", {"h": backend.h_sp, "a": backend.a_sp},
            {"inf": 1e6, "error_on_fail": False, "hpipm": {"iter_max": 1}},
        )
    x_far = x0.copy()
    x_far[2] += 4.0
    failed = controller.step(x_far, reference)
    _assert_safe(failed)
    assert failed.fallback == SHIFTED_PLAN and not failed.success
    if hasattr(backend, "set_iter_max"):
        backend.set_iter_max(100)
    else:
        backend.qp = healthy_qp
    recovered = controller.step(x0, reference)
    assert recovered.fallback == "" and recovered.success


def test_a_reset_keeps_the_runs_counts_and_a_new_run_clears_them(scripted):
    """reset() is a cold restart inside a run (its fallbacks still count); clear_counts() starts a
    new run's counts, as a fresh process's (the in-process loop's reset, a node's new episode)."""
    solver, controller = scripted
    solver.script = ["ok", "fail", "fail"]
    for k in range(3):
        controller.step(*_inputs(k * CONFIG.dt_s))
    assert controller.failures == 2 and sum(controller.fallbacks.values()) == 2 and controller.last_error
    controller.reset()
    assert controller.failures == 2 and sum(controller.fallbacks.values()) == 2
    controller.clear_counts()
    assert controller.failures == 0 and not controller.fallbacks and controller.last_error == ""


def test_a_new_run_clears_the_rti_rescue_count():
    controller = SafeController(RtiSolver(shared_ocp(CONFIG, PARAMS)))
    controller.solver.rescues, controller.solver.last_divergence = 3, "shooting gap 2 > 1.0"
    controller.reset()
    assert controller.solver.rescues == 3
    controller.clear_counts()
    assert controller.solver.rescues == 0 and controller.solver.last_divergence == ""
