"""The RTI's QP layer (qp_backend): HPIPM through its C API against CasADi's conic interface on
the same QPs, the structure checks that send a problem it cannot take to the conic path, and the
shim's typed signatures."""

from __future__ import annotations

import ctypes
import dataclasses

import casadi as ca
import numpy as np
import pytest
from q2p_mpc_node.config import MpcConfig
from q2p_mpc_node.guard import SafeController
from q2p_mpc_node.ocp import Ocp
from q2p_mpc_node.solvers import make_solver
from q2p_quad_sim.sim import QuadSim
from q2p_vehicle.params import QuadParams

from q2p_mpc_node import qp_backend, references
from q2p_vehicle import compiled

PARAMS = QuadParams()
CONFIG = MpcConfig(codegen=False)
STEPS = 20

def _closed_loop(config, steps=STEPS):
    """Plans of a closed loop from a 5 m offset of a climbing turn, and its solver."""
    reference = references.climbing_turn(speed_mps=18.0, duration_s=5.0)
    x0 = reference.at(0.0).copy()
    x0[:3] += (0.0, 3.0, 4.0)
    controller = SafeController(make_solver(config, PARAMS))
    sim = QuadSim(PARAMS, x0_ned=x0)
    plans = []
    for k in range(steps):
        solution = controller.step(sim.state, reference.horizon(k * config.dt_s, config.nodes, config.dt_s))
        controller.prepare()
        assert solution.fallback == ""
        plans.append(solution)
        sim.step(solution.u_plan[0], config.dt_s)
    return plans, controller.solver


def test_direct_hpipm_flies_the_conic_interfaces_plans():
    """Same closed loop, HPIPM called directly vs through CasADi: the plans agree to the IPM's
    tolerance (the same QP; CasADi's boxes the free states at +-1e6 and keeps x_0 as a variable
    fixed by bounds, the direct one eliminates x_0), in no more interior-point iterations."""
    direct, solver = _closed_loop(CONFIG)
    assert isinstance(solver.backend, qp_backend.HpipmBackend)
    conic, other = _closed_loop(dataclasses.replace(CONFIG, qp_direct=False))
    assert isinstance(other.backend, qp_backend.ConicBackend)
    for a, b in zip(direct, conic, strict=True):
        np.testing.assert_allclose(a.u_plan, b.u_plan, rtol=0, atol=1e-5)
        np.testing.assert_allclose(a.x_plan, b.x_plan, rtol=0, atol=1e-4)
        assert a.iterations <= b.iterations


def test_direct_qp_solution_is_the_dense_kkt_solution_where_no_bound_is_active():
    """A QP with the controls' bounds far away (hover, on the reference): the step HPIPM returns
    solves the equality-constrained KKT system of H, g, A written out densely."""
    solver = make_solver(CONFIG, PARAMS)
    ocp = solver.ocp
    x0 = np.zeros(ocp.nx)
    reference = np.zeros((ocp.N + 1, ocp.nx))
    reference[:, 2] = 0.3  # 0.3 m down: a small step, thrust stays well inside (0, 1)
    w = ocp.cold_guess(x0)
    backend = solver.backend
    token = backend.linearize(w)
    p = ocp.parameters(x0, reference)
    step = backend.solve(token, w, p, np.zeros(ocp.nw), np.zeros(ocp.ng), warm=False)
    assert step.success
    u = (w + step.dw)[ocp.u_index]
    assert np.all((u > 0.05) & (u < 0.95))  # no bound active: the KKT system is linear
    assert step.iterations == 0  # ... so the bound-free Riccati step is the answer, no IPM
    # The dense KKT system of the same stage blocks, evaluated by CasADi and solved by NumPy.
    d = ocp.disturbance(None)  # the disturbance block the stage function also takes (none here)
    A, B, b, Q, S, R = (np.asarray(v) for v in backend.stages.fn(w, d)[:6])
    nx, nu, N = ocp.nx, ocp.nu, ocp.N
    H = np.zeros((ocp.nw, ocp.nw))
    Aeq = np.zeros((ocp.ng + nx, ocp.nw))
    for k in range(N + 1):
        xi = ocp.x_index[k]
        H[np.ix_(xi, xi)] = Q[:, k * nx:(k + 1) * nx]
        if k < N:
            ui = ocp.u_index[k]
            H[np.ix_(ui, ui)] = R[:, k * nu:(k + 1) * nu]
            H[np.ix_(ui, xi)] = S[:, k * nx:(k + 1) * nx]
            H[np.ix_(xi, ui)] = S[:, k * nx:(k + 1) * nx].T
            rows = slice(k * nx, (k + 1) * nx)
            Aeq[rows, xi] = A[:, k * nx:(k + 1) * nx]
            Aeq[rows, ui] = B[:, k * nu:(k + 1) * nu]
            Aeq[rows, ocp.x_index[k + 1]] = -np.eye(nx)
    Aeq[ocp.ng:, ocp.x_index[0]] = np.eye(nx)  # dx_0 = x0 - w_0 = 0 here
    g = backend.gradient.copy()
    rhs_eq = np.concatenate([-b.ravel(order="F"), x0 - w[ocp.x_index[0]]])
    kkt = np.block([[H, Aeq.T], [Aeq, np.zeros((Aeq.shape[0], Aeq.shape[0]))]])
    dw = np.linalg.solve(kkt, np.concatenate([-g, rhs_eq]))[: ocp.nw]
    np.testing.assert_allclose(step.dw, dw, rtol=0, atol=1e-9)  # exact, not to an IPM's tolerance
    assert not np.any(step.lam_x)  # no bound active: no bound multiplier
    # The IPM on the same QP (qp_unconstrained_first off) lands on it to its tolerance.
    ipm = make_solver(dataclasses.replace(CONFIG, qp_unconstrained_first=False), PARAMS).backend
    ipm_step = ipm.solve(ipm.linearize(w), w, p, np.zeros(ocp.nw), np.zeros(ocp.ng), warm=False)
    assert ipm_step.success and ipm_step.iterations > 0
    np.testing.assert_allclose(ipm_step.dw, dw, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ipm_step.lam_a, step.lam_a, rtol=0, atol=1e-5)


def _first_qp(config):
    """The first QP of a cold start 5 m off a climbing turn, solved by config's direct backend."""
    solver = make_solver(config, PARAMS)
    ocp, backend = solver.ocp, solver.backend
    reference = references.climbing_turn(speed_mps=18.0, duration_s=5.0)
    x0 = reference.at(0.0).copy()
    x0[:3] += (0.0, 3.0, 4.0)
    w = ocp.cold_guess(x0)
    p = ocp.parameters(x0, reference.horizon(0.0, ocp.N, config.dt_s))
    return ocp, backend, backend.solve(backend.linearize(w), w, p, np.zeros(ocp.nw), np.zeros(ocp.ng), warm=False)


def test_a_qp_whose_bound_free_step_leaves_a_bound_is_the_ipms_to_the_bit():
    """5 m off the reference, the bound-free step asks for more thrust than the motors have: the
    IPM solves that QP, and the attempt before it changes none of its bits."""
    ocp, backend, step = _first_qp(CONFIG)
    _, _, ipm_step = _first_qp(dataclasses.replace(CONFIG, qp_unconstrained_first=False))
    assert step.success and step.iterations > 0
    np.testing.assert_array_equal(step.dw, ipm_step.dw)
    np.testing.assert_array_equal(step.lam_x, ipm_step.lam_x)
    np.testing.assert_array_equal(step.lam_a, ipm_step.lam_a)
    u = step.dw[ocp.u_index]
    lb, ub = backend.lbx[ocp.u_index], backend.ubx[ocp.u_index]
    assert np.any(np.isclose(u, lb, atol=1e-6) | np.isclose(u, ub, atol=1e-6))  # a bound is active
    assert np.any(step.lam_x[ocp.u_index] != 0.0)


def test_the_bound_free_step_flies_the_ipms_plans():
    """The 5 m offset's closed loop with and without the bound-free step first: while a bound is
    active the IPM flies both loops to the bit; once the thrust is back inside the motors' range the
    bound-free step takes over (no IPM iteration) and the plans stay the IPM's to its tolerance."""
    fast, _ = _closed_loop(CONFIG)
    ipm, _ = _closed_loop(dataclasses.replace(CONFIG, qp_unconstrained_first=False))
    first_free = next(k for k, p in enumerate(fast) if p.iterations == 0)
    assert 0 < first_free < len(fast) - 3
    assert all(p.iterations == 0 for p in fast[first_free:])
    assert all(p.iterations > 0 for p in ipm)
    for k, (a, b) in enumerate(zip(fast, ipm, strict=True)):
        if k < first_free:
            np.testing.assert_array_equal(a.u_plan, b.u_plan)
        np.testing.assert_allclose(a.u_plan, b.u_plan, rtol=0, atol=1e-5)
        np.testing.assert_allclose(a.x_plan, b.x_plan, rtol=0, atol=1e-4)


def test_a_qp_that_is_not_stagewise_is_refused_with_its_reason():
    """A Hessian that couples two stages is no OCP QP: the direct backend refuses it (and
    make_backend then takes the conic interface)."""
    ocp = Ocp(CONFIG, PARAMS)
    w = ocp.w_sym
    coupled = ca.sumsqr(w[ocp.x_index[0][0]] - w[ocp.x_index[2][0]])  # x_0 and x_2 in one term
    h = ca.hessian(coupled, w)[0] + ca.SX.eye(ocp.nw)
    j_g = ca.jacobian(ocp.gaps_sym, w)
    zeros = ca.SX.zeros(ocp.nw)
    prep = ca.Function("p", [w], [h, j_g, -ocp.gaps_sym, zeros, zeros, zeros, ca.SX(0)])
    stages, why = qp_backend.blocks_of(prep, ocp)
    assert stages is None and "block-diagonal" in why


def test_bounds_that_differ_between_stages_are_refused():
    ocp = Ocp(CONFIG, PARAMS)
    lbx = np.full(ocp.nw, -np.inf)
    ubx = np.full(ocp.nw, np.inf)
    lbx[ocp.u_index] = 0.0
    ubx[ocp.u_index] = 1.0
    assert qp_backend.bounded_indices(lbx, ubx, ocp) is not None
    idxbx, idxbu = qp_backend.bounded_indices(lbx, ubx, ocp)
    assert idxbx.size == 0 and list(idxbu) == [0, 1, 2, 3]  # no state is boxed
    lbx[ocp.x_index[3][2]] = -1.0  # one state bounded at one stage only
    assert qp_backend.bounded_indices(lbx, ubx, ocp) is None


def test_without_a_compiler_the_direct_backend_still_solves(monkeypatch, tmp_path):
    """The shim is built at setup: a process without a compiler still takes HPIPM directly, its
    generated functions interpreted (nothing cached in tmp_path)."""
    monkeypatch.setattr(compiled, "compiler", lambda: None)
    config = dataclasses.replace(CONFIG, codegen=True, cache_dir=str(tmp_path))
    solver = make_solver(config, PARAMS)
    assert isinstance(solver.backend, qp_backend.HpipmBackend)
    assert not solver.backend.stages.compiled and not list(tmp_path.glob("*.so"))
    plans, _ = _closed_loop(config, steps=3)
    assert all(p.success for p in plans)


def test_the_shim_refuses_buffers_of_the_wrong_type():
    """Its functions carry their C signatures: an index array must be int32, a handle a q2p_qp."""
    so = qp_backend.shim_library()
    idx = np.zeros(1, dtype=np.int32)
    with pytest.raises(ctypes.ArgumentError):
        so.q2p_qp_new(2, 3, 1, 1, idx.astype(np.float64), 0, idx, 3, 3, 10, 0.5, 1)
    with pytest.raises(ctypes.ArgumentError):
        so.q2p_qp_set_iter_max(ctypes.c_void_p(1), 1, 10)


def _built_by_the_solver():
    raise AssertionError("the RTI solver builds its functions on its problem")


@pytest.mark.parametrize("estimate_disturbance", [False, True])
def test_the_stage_blocks_by_stage_are_the_whole_horizon_function_bit_for_bit(estimate_disturbance):
    """by_stage (one function per kind of stage in a loop) computes exactly what blocks_of's
    whole-horizon function does, at iterates far from any optimum."""
    config = dataclasses.replace(CONFIG, estimate_disturbance=estimate_disturbance)
    solver = make_solver(config, PARAMS)
    ocp = solver.ocp
    prep = solver.backend.stages.fn  # what the solver flies
    whole, why = qp_backend.blocks_of(ocp.memo("rti_functions", _built_by_the_solver)[0], ocp)
    assert whole is not None, why
    assert prep.name().endswith("_by_stage")
    rng = np.random.default_rng(3)
    guess = ocp.cold_guess(np.r_[0.0, 0.0, -10.0, 5.0, 0.0, 0.0, 0.1, 0.05, 1.0, 0.0, 0.0, 0.0])
    for _ in range(5):
        w = guess + 0.3 * rng.standard_normal(ocp.nw)
        d = 0.5 * rng.standard_normal(ocp.nd)
        for a, b in zip(whole(w, d), prep(w, d), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))


def test_a_stage_block_that_reads_another_stage_is_refused():
    ocp = make_solver(CONFIG, PARAMS).ocp
    w, d = ocp.w_sym, ocp.d_sym
    stages, why = qp_backend.blocks_of(ocp.memo("rti_functions", _built_by_the_solver)[0], ocp)
    outs = stages.call([w, d])
    outs[2] = outs[2] + w[ocp.x_index[5][0]]  # stage 0's gap reads x_5
    tampered = ca.Function("tampered", [w, d], outs, stages.name_in(), stages.name_out())
    with pytest.raises(ValueError, match="another stage"):
        qp_backend.by_stage(tampered, ocp)
