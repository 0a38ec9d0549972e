"""The real-time iteration split into preparation and feedback: the same plans as the
former one-shot step, whenever the preparation runs, and a feedback that never linearizes."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.ocp import U_MAX, U_MIN
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references, rti

PARAMS = QuadParams()
# Interpreted CasADi (no compile on a cold cache, same numbers); angles weighted too, so the
# wrapped tracking terms are exercised; the sim weights of config/sim.yaml on the positions.
CONFIG = MpcConfig(codegen=False, state_weights=(10.0, 10.0, 10.0) + (0.0,) * 3 + (0.5, 0.5, 0.5) + (0.0,) * 3)
STEPS = 25


@pytest.fixture(scope="module")
def problems():
    """A sequence of problems a closed loop met: a climbing turn from a 5 m offset."""
    reference = references.climbing_turn(speed_mps=18.0, duration_s=5.0)
    x0 = reference.at(0.0).copy()
    x0[:3] += (0.0, 3.0, 4.0)
    controller = SafeController(make_solver(CONFIG, PARAMS))
    sim = QuadSim(PARAMS, x0_ned=x0)
    out = []
    for k in range(STEPS):
        horizon = reference.horizon(k * CONFIG.dt_s, CONFIG.nodes, CONFIG.dt_s)
        state = sim.state.copy()
        out.append((state, horizon))
        solution = controller.step(state, horizon)
        controller.prepare()
        sim.step(solution.u_plan[0], CONFIG.dt_s)
    assert controller.failures == 0
    return out


def _plans(solver, problems, prepare_ahead: bool):
    plans = []
    for x0, horizon in problems:
        solution = solver.solve(x0, horizon)
        assert solution.success
        plans.append((solution.u_plan.copy(), solution.x_plan.copy()))
        if prepare_ahead:
            solver.prepare()
    return plans


def test_preparing_ahead_or_inline_gives_bit_identical_plans(problems):
    """The node prepares after publishing, the in-process loop inside the next solve: the
    preparation depends on the last solution only, so both fly the same bits (lock-step)."""
    ahead = _plans(make_solver(CONFIG, PARAMS), problems, prepare_ahead=True)
    inline = _plans(make_solver(CONFIG, PARAMS), problems, prepare_ahead=False)
    for (u_a, x_a), (u_i, x_i) in zip(ahead, inline, strict=True):
        np.testing.assert_array_equal(u_a, u_i)
        np.testing.assert_array_equal(x_a, x_i)


class _OneShotRti:
    """The former one-shot step, written out: shift, one fused linearization of the whole cost at
    (w, p) (the Jacobian of the full residual, the wrapped tracking terms included), one QP."""

    def __init__(self, solver):
        ocp = solver.ocp
        self.ocp, self.solver = ocp, solver
        w, p = ocp.w_sym, ocp.p_sym
        j_r = ca.jacobian(ocp.residual_sym, w)
        lbw, ubw = [-ca.inf] * ocp.nw, [ca.inf] * ocp.nw
        for i, j in enumerate(ocp.x_index[0]):
            lbw[j] = ubw[j] = p[i]
        for j in ocp.u_index.ravel():
            lbw[j], ubw[j] = U_MIN, U_MAX
        # Its QP through CasADi's conic interface with the warm steps' options (the former path).
        opts = dict(rti._QP_OPTIONS["hpipm"], error_on_fail=False, **rti._WARM_QP_OPTIONS["hpipm"])
        sp = {"h": (ca.mtimes(j_r.T, j_r) + ca.SX.eye(ocp.nw)).sparsity(),
              "a": ca.jacobian(ocp.gaps_sym, w).sparsity()}
        self.qp = ca.conic("one_shot_qp", "hpipm", sp, opts)
        self.zero_w = ca.DM.zeros(ocp.nw)
        self.lin = ca.Function("one_shot_lin", [w, p], [
            ca.mtimes(j_r.T, j_r) + ocp.config.rti_damping * ca.SX.eye(ocp.nw), ca.mtimes(j_r.T, ocp.residual_sym),
            ca.jacobian(ocp.gaps_sym, w), -ocp.gaps_sym, ca.vertcat(*lbw) - w, ca.vertcat(*ubw) - w,
        ])

    def step(self, w_prev, lam_x, lam_a, x0, horizon):
        s = self.solver
        w, lam_x, lam_a = s.shift(w_prev, lam_x, lam_a)
        x0 = np.array(x0, dtype=float)
        guess_yaw = float(w[self.ocp.x_index[0][8]])  # the shifted guess's x_0: the last plan's x_1
        x0[8] = guess_yaw + np.arctan2(np.sin(x0[8] - guess_yaw), np.cos(x0[8] - guess_yaw))
        h, g, a, lba, lbx, ubx = self.lin(w, ca.DM(self.ocp.parameters(x0, horizon)))
        qp = self.qp
        sol = qp(h=h, g=g, a=a, lba=lba, uba=lba, lbx=lbx, ubx=ubx, x0=self.zero_w, lam_x0=lam_x, lam_a0=lam_a)
        assert qp.stats()["success"]
        return np.asarray(w).ravel() + np.asarray(sol["x"]).ravel()


def test_split_step_matches_the_former_one_shot_step(problems):
    """On each problem of the sequence, from the same previous solution: the split step's plan is
    the one-shot step's to rounding (the constant tracking Jacobian and the gradient's summation
    order differ in the last bits only)."""
    # Through CasADi's conic interface, as the one-shot step: this compares the linearizations;
    # the direct HPIPM interface is compared with that one in test_mpc_qp_backend.py.
    solver = make_solver(dataclasses.replace(CONFIG, qp_direct=False), PARAMS)
    one_shot = _OneShotRti(solver)
    compared = 0
    for x0, horizon in problems:
        previous = solver.warm_start
        solution = solver.solve(x0, horizon)
        assert solution.success
        if previous is not None:
            w_ref = one_shot.step(*previous, x0, horizon)
            x_ref, u_ref = solver.ocp.unpack(w_ref)
            np.testing.assert_allclose(solution.u_plan, np.clip(u_ref, U_MIN, U_MAX), rtol=0, atol=1e-8)
            np.testing.assert_allclose(solution.x_plan, x_ref, rtol=0, atol=1e-7)
            compared += 1
        solver.prepare()
    assert compared == STEPS - 1


def test_the_feedback_does_not_linearize(problems):
    """After prepare(), a solve calls the small feedback function once and the linearization not
    at all; the preparation is the one that linearizes."""
    solver = make_solver(CONFIG, PARAMS)
    calls = {"prep": 0, "feedback": 0}

    def counting(name, fn):
        def call(*args, **kwargs):
            calls[name] += 1
            return fn(*args, **kwargs)
        return call

    backend = solver.backend  # the QP layer: linearize (the preparation), solve (the feedback's QP)
    backend.linearize = counting("prep", backend.linearize)
    backend.solve = counting("feedback", backend.solve)
    (x0, horizon), rest = problems[0], problems[1:6]
    solver.solve(x0, horizon)  # the cold start: an SQP, linearizing at every iteration
    for x0, horizon in rest:
        solver.prepare()
        calls.update(prep=0, feedback=0)
        solution = solver.solve(x0, horizon)
        assert solution.success
        assert calls == {"prep": 0, "feedback": 1}
        assert solution.feedback_time_s <= solution.solve_time_s
    solver.prepare()
    assert calls["prep"] == 1
    solver.prepare()  # prepared already: nothing to do until the next solve
    assert calls["prep"] == 1
