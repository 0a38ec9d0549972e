"""Gauss-Newton iterations in the RTI's preparation (rti_prepare_iterations): the feedback stays one
QP and never linearizes, and from a 5 m offset the loop settles where the plain one-iteration RTI
leaves a steady error (src/q2p_mpc_node/README.md, "Preparation iterations")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from q2p_mpc_node.closed_loop import run_closed_loop
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import references

PARAMS = QuadParams()
# The sim profile's position weights, interpreted CasADi (no compile on a cold cache).
CONFIG = MpcConfig(codegen=False, state_weights=(10.0, 10.0, 10.0) + (0.0,) * 9)
OFFSET_M = (0.0, 3.0, 4.0)  # 5 m
DURATION_S = 6.0
STEADY_FROM_S = 4.0


@pytest.mark.parametrize("bad", [-1, -100])
def test_a_bad_count_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="rti_prepare_iterations"):
        MpcConfig(rti_prepare_iterations=bad)


def _offset_flight(prepare_iterations: int):
    config = dataclasses.replace(CONFIG, rti_prepare_iterations=prepare_iterations)
    reference = references.climbing_turn(speed_mps=18.0, duration_s=DURATION_S + 2.0)
    x0 = reference.at(0.0).copy()
    x0[:3] += OFFSET_M
    controller = SafeController(make_solver(config, PARAMS))
    result = run_closed_loop(controller, QuadSim(PARAMS, x0_ned=x0), reference, DURATION_S, control_period_s=0.02)
    error_m = np.linalg.norm(result.states_ned[:, :3] - result.reference_ned[:, :3], axis=1)
    return controller, result, error_m


@pytest.fixture(scope="module")
def flights():
    return {n: _offset_flight(n) for n in (0, 1)}


def test_from_a_5m_offset_the_steady_error_goes_where_the_plain_rti_leaves_one(flights):
    """Measured: plain RTI 2.1 cm at most over 4-6 s, one preparation iteration 0.36 cm."""
    steady = {}
    for n, (controller, result, error_m) in flights.items():
        assert controller.failures == 0 and not any(result.fallbacks)
        steady[n] = float(error_m[result.times_s >= STEADY_FROM_S].max())
    assert steady[1] < 0.005
    assert steady[1] < 0.25 * steady[0]


def test_the_feedback_stays_one_qp_without_a_linearization():
    """The iterations run in prepare(); solve() calls the QP once and linearizes not at all."""
    solver = make_solver(dataclasses.replace(CONFIG, rti_prepare_iterations=2), PARAMS)
    reference = references.climbing_turn(speed_mps=18.0, duration_s=3.0)
    calls = {"linearize": 0, "qp": 0}
    backend = solver.backend
    linearize, qp = backend.linearize, backend.solve

    def counting_linearize(*args, **kwargs):
        calls["linearize"] += 1
        return linearize(*args, **kwargs)

    def counting_qp(*args, **kwargs):
        calls["qp"] += 1
        return qp(*args, **kwargs)

    backend.linearize, backend.solve = counting_linearize, counting_qp
    dt = CONFIG.dt_s
    solver.solve(reference.at(0.0), reference.horizon(0.0, CONFIG.nodes, dt))  # cold start: an SQP
    for k in range(1, 6):
        calls.update(linearize=0, qp=0)
        solver.prepare()
        # Up to 2 iterations (each a linearization and a QP; fewer once the step is below
        # rti_step_tol), then the linearization the feedback uses.
        assert 2 <= calls["linearize"] <= 3 and calls["qp"] == calls["linearize"] - 1
        calls.update(linearize=0, qp=0)
        solution = solver.solve(reference.at(k * dt), reference.horizon(k * dt, CONFIG.nodes, dt))
        assert solution.success and calls == {"linearize": 0, "qp": 1}


def test_off_the_preparation_is_the_plain_rti(flights):
    """rti_prepare_iterations 0 (the default): one linearization per preparation, as before."""
    assert MpcConfig().rti_prepare_iterations == 0
    solver = make_solver(CONFIG, PARAMS)
    reference = references.climbing_turn(speed_mps=18.0, duration_s=3.0)
    dt = CONFIG.dt_s
    solver.solve(reference.at(0.0), reference.horizon(0.0, CONFIG.nodes, dt))
    calls = {"linearize": 0}
    linearize = solver.backend.linearize

    def counting(*args, **kwargs):
        calls["linearize"] += 1
        return linearize(*args, **kwargs)

    solver.backend.linearize = counting
    solver.prepare()
    assert calls["linearize"] == 1
