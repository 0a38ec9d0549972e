"""The QP layer of the real-time iteration: the Gauss-Newton QP in the step dw, linearized once per
step (the preparation) and solved with the new x0 and reference (the feedback).

Both backends take the same two CasADi functions from the RTI (rti.py), generic in the state,
input and parameter sizes:
  prep(w) -> (H, A, lba, lbx, ubx, g_own, cost_own)   H = J^T J + damping, A = d gaps / dw, lba = -gaps,
                                                     lbx/ubx = bounds of dw, the own-cost gradient
  feedback(w, p, g_own, lbx, ubx, cost_own) -> (g, lbx, ubx, cost)   (x0 bounds, tracking gradient)
and solve min 0.5 dw'H dw + g'dw s.t. A dw = lba, lbx <= dw <= ubx.

- HpipmBackend (qp_solver hpipm, qp_direct true): HPIPM through its own C API (csrc/q2p_hpipm.c,
  built at setup: q2p_native, native_helpers.HPIPM). The stage blocks
  (A_k, B_k, gaps_k, Q_k, S_k, R_k) come out of one generated function (a loop over the stages:
  by_stage) evaluated into NumPy buffers, the QP data structures and IPM workspaces are created
  once, no state carries a bound (CasADi's interface boxes every free state at +-1e6; x_0, fixed,
  is eliminated: stage 0 has no state), and the feedback is one generated call plus one solver
  call on preallocated buffers (no NumPy <-> DM conversion).
- ConicBackend: CasADi's conic interface (every other qp_solver of config.QP_SOLVERS, or
  qp_direct false; its functions compiled when codegen is on and a compiler is found).
"""

from __future__ import annotations

import ctypes
import functools
import logging
from dataclasses import dataclass

import casadi as ca
import numpy as np

import q2p_native as native
from q2p_vehicle import compiled

from . import native_helpers

LOG = logging.getLogger("q2p_mpc_node.qp_backend")

# enum hpipm_mode
HPIPM_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
HPIPM_STATUS = ("SUCCESS", "MAX_ITER", "MIN_STEP", "NAN_SOL", "INCONS_EQ")
# HPIPM minimizes 0.5 x'Qx + q'x with Q, q given as half of H and g here (CasADi's interface does
# the same): the interior-point path (its mu0 and tolerances are absolute) then matches the one the
# RTI was tuned on, and the multipliers come back in CasADi's scale.
HPIPM_HSCALE = 0.5


@dataclass
class QpStep:
    dw: np.ndarray
    lam_x: np.ndarray
    lam_a: np.ndarray
    cost: float  # the OCP cost at the linearization point
    status: str
    iterations: int
    success: bool


class ConicBackend:
    """The QP through ca.conic (DMs in, DMs out)."""

    name = "conic"

    def __init__(self, prep: ca.Function, feedback: ca.Function, h_sp, a_sp, qp_solver: str, cold_opts, warm_opts):
        self._prep, self._feedback = prep, feedback
        self.h_sp, self.a_sp = h_sp, a_sp
        self.qp_cold = ca.conic("t2p_rti_qp_cold", qp_solver, {"h": h_sp, "a": a_sp}, cold_opts)
        self.qp = ca.conic("t2p_rti_qp", qp_solver, {"h": h_sp, "a": a_sp}, warm_opts)
        self._zero_w = ca.DM.zeros(h_sp.size1())

    def linearize(self, w: np.ndarray, d=None):
        """d: the disturbance block the model predicts with (empty without the estimator)."""
        return self._prep(w, np.zeros(0) if d is None else d)

    def solve(self, prepared, w, p, lam_x, lam_a, warm: bool) -> QpStep:
        h, a, lba, lbx, ubx, g_own, cost_own = prepared
        g, lbx, ubx, cost = self._feedback(w, p, g_own, lbx, ubx, cost_own)
        qp = self.qp if warm else self.qp_cold
        sol = qp(h=h, g=g, a=a, lba=lba, uba=lba, lbx=lbx, ubx=ubx, x0=self._zero_w, lam_x0=lam_x, lam_a0=lam_a)
        stats = qp.stats()
        return QpStep(
            dw=np.asarray(sol["x"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            lam_a=np.asarray(sol["lam_a"]).ravel(),
            cost=float(cost),
            status=str(stats.get("return_status", "")),
            iterations=int(stats.get("iter_count", 0) or 0),
            success=bool(stats.get("success", False)),
        )


class _QpWorkspace(ctypes.Structure):
    """csrc/q2p_hpipm.c's q2p_qp, opaque here."""


_QP = ctypes.POINTER(_QpWorkspace)
_F64, _I32 = native.F64_POINTER, native.I32_POINTER


@functools.cache
def shim_library() -> ctypes.CDLL:
    """csrc/q2p_hpipm.c, built at setup against the casadi wheel's HPIPM and BLASFEO
    (native_helpers.HPIPM), with its functions' signatures (loaded once a process)."""
    so = native.load(native_helpers.HPIPM)
    so.q2p_qp_new.restype = _QP
    so.q2p_qp_new.argtypes = [ctypes.c_int] * 4 + [native.I32_ARRAY, ctypes.c_int, native.I32_ARRAY] + \
        [ctypes.c_int] * 3 + [ctypes.c_double, ctypes.c_int]
    so.q2p_qp_free.restype = None
    so.q2p_qp_free.argtypes = [_QP]
    # The model's and the solution's buffers are fixed: bound once as typed pointers.
    so.q2p_qp_set_model.restype = None
    so.q2p_qp_set_model.argtypes = [_QP] + [_F64] * 6
    so.q2p_qp_solve.restype = None
    so.q2p_qp_solve.argtypes = [_QP, ctypes.c_int] + [_F64] * 6 + [_I32]
    so.q2p_qp_set_iter_max.restype = None
    so.q2p_qp_set_iter_max.argtypes = [_QP, ctypes.c_int, ctypes.c_int]
    return so


def blocks_of(prep: ca.Function, ocp):
    """The stage blocks of prep's H and A, or why the QP is not a stage-wise OCP QP."""
    nx, N = ocp.nx, ocp.N
    ins = prep.sx_in()
    h, a, lba, lbx, ubx, g_own, cost_own = prep.call(ins)
    xi = [list(map(int, ocp.x_index[k])) for k in range(N + 1)]
    ui = [list(map(int, ocp.u_index[k])) for k in range(N)]
    A, B, Q, S, R = [], [], [], [], []
    nnz_a = nnz_h = 0
    for k in range(N):
        rows = list(range(k * nx, (k + 1) * nx))
        A.append(a[rows, xi[k]])
        B.append(a[rows, ui[k]])
        eye = a[rows, xi[k + 1]]
        if ca.depends_on(eye, ca.vertcat(*ins)) or not np.array_equal(np.array(ca.DM(eye)), -np.eye(nx)):
            return None, f"gap Jacobian of x_{k + 1} is not -I"
        nnz_a += A[-1].nnz() + B[-1].nnz() + eye.nnz()
        Q.append(h[xi[k], xi[k]])
        S.append(h[ui[k], xi[k]])
        R.append(h[ui[k], ui[k]])
        nnz_h += Q[-1].nnz() + 2 * S[-1].nnz() + R[-1].nnz()
    Q.append(h[xi[N], xi[N]])
    nnz_h += Q[-1].nnz()
    if nnz_a != a.nnz():
        return None, "the gap Jacobian couples more than neighbouring stages"
    if nnz_h != h.nnz():
        return None, "the Hessian is not block-diagonal by stage"
    d = ca.densify
    outputs = [d(ca.horzcat(*A)), d(ca.horzcat(*B)), d(-lba), d(ca.horzcat(*Q)), d(ca.horzcat(*S)),
               d(ca.horzcat(*R)), d(lbx), d(ubx), d(g_own), d(cost_own)]
    names = ["A", "B", "b", "Q", "S", "R", "lbx", "ubx", "g_own", "cost_own"]
    return ca.Function(f"{prep.name()}_stages", ins, outputs, prep.name_in(), names, {"cse": True}), ""


def by_stage(stages: ca.Function, ocp) -> ca.Function:
    """blocks_of's function rebuilt from one function per kind of stage, called once per stage
    (CasADi's map: a loop in the generated C), the same numbers bit for bit.

    The whole-horizon function is straight-line code (1.7 MB compiled at N = 20): fetched cold from
    memory at every call, it took ~0.8 ms in the env's tick against 80 us in a tight loop. A stage's
    code (its blocks depend on x_k, u_k, x_{k+1} and d alone, checked here) is a twentieth of that
    and stays in cache across the horizon. Stages whose functions are identical (every one but the
    first: no state cost on the fixed x_0) share one."""
    nx, nu, N, nw = ocp.nx, ocp.nu, ocp.N, ocp.nw
    stride = nx + nu
    w, d = stages.sx_in()
    a_blocks, b_blocks, gaps, q_blocks, s_blocks, r_blocks, lbx, ubx, g_own, cost_own = stages.call([w, d])

    def local(name: str, outputs: list, indices: list) -> ca.Function:
        """outputs as a function of w[indices] and d (ValueError if they depend on more of w)."""
        others = sorted(set(range(nw)) - set(indices))
        if others and ca.depends_on(ca.vertcat(*[ca.vec(o) for o in outputs]), w[others]):
            raise ValueError(f"{name}: a stage block depends on another stage's variables")
        z = ca.SX.sym("z", len(indices))
        outputs = ca.substitute(outputs, [w[indices]], [z])
        return ca.Function(name, [z, d], [ca.densify(o) for o in outputs], {"cse": True})

    def z_index(k: int) -> list[int]:
        return [*map(int, ocp.x_index[k]), *map(int, ocp.u_index[k]), *map(int, ocp.x_index[k + 1])]

    stage_fns = []
    for k in range(N):
        own = list(range(k * stride, (k + 1) * stride))  # x_k, u_k: w's layout
        columns_x, columns_u = slice(k * nx, (k + 1) * nx), slice(k * nu, (k + 1) * nu)
        stage_fns.append(local(f"{stages.name()}_stage", [
            a_blocks[:, columns_x], b_blocks[:, columns_u], gaps[k * nx:(k + 1) * nx], q_blocks[:, columns_x],
            s_blocks[:, columns_x], r_blocks[:, columns_u], lbx[own], ubx[own], g_own[own]], z_index(k)))
    last = list(map(int, ocp.x_index[N]))
    terminal = local(f"{stages.name()}_terminal", [q_blocks[:, N * nx:], lbx[last], ubx[last], g_own[last]], last)
    own_cost = ca.Function(f"{stages.name()}_cost_own", [w, d], [cost_own], {"cse": True})

    w_mx, d_mx = ca.MX.sym("w", nw), ca.MX.sym("d", d.numel())
    runs: dict[str, list[int]] = {}  # a kind of stage (its serialized function) -> its stages
    for k, fn in enumerate(stage_fns):
        runs.setdefault(fn.serialize(), []).append(k)
    per_stage: list = [None] * N
    for ks in runs.values():
        fn = stage_fns[ks[0]]
        mapped = fn.map(len(ks), "serial")
        outs = mapped(ca.horzcat(*[w_mx[z_index(k)] for k in ks]), ca.repmat(d_mx, 1, len(ks)))
        for j, k in enumerate(ks):
            per_stage[k] = [o[:, j * fn.size2_out(i):(j + 1) * fn.size2_out(i)] for i, o in enumerate(outs)]
    end = terminal(w_mx[last], d_mx)

    def column(i):
        return [stage[i] for stage in per_stage]

    outputs = [ca.horzcat(*column(0)), ca.horzcat(*column(1)), ca.vertcat(*column(2)),
               ca.horzcat(*column(3), end[0]), ca.horzcat(*column(4)), ca.horzcat(*column(5)),
               ca.vertcat(*column(6), end[1]), ca.vertcat(*column(7), end[2]), ca.vertcat(*column(8), end[3]),
               own_cost(w_mx, d_mx)]
    return ca.Function(f"{stages.name()}_by_stage", [w_mx, d_mx], outputs, stages.name_in(), stages.name_out())


def _stage_function(prep: ca.Function, ocp):
    """(the stage blocks' function, by stage, or None, why not)."""
    stages, why = blocks_of(prep, ocp)
    if stages is None:
        return None, why
    try:
        return by_stage(stages, ocp), ""
    except ValueError as exc:
        return None, str(exc)


def _dense(fn: ca.Function) -> ca.Function:
    ins = fn.sx_in()
    return ca.Function(f"{fn.name()}_dense", ins, [ca.densify(v) for v in fn.call(ins)], fn.name_in(),
                       fn.name_out(), {"cse": True})


def bounded_indices(lbx: np.ndarray, ubx: np.ndarray, ocp):
    """Indices of bounded states (stages 1..N) and inputs (0..N-1), the same at every stage, or None."""
    finite = np.isfinite(lbx) | np.isfinite(ubx)
    xs = [tuple(np.nonzero(finite[ocp.x_index[k]])[0]) for k in range(1, ocp.N + 1)]
    us = [tuple(np.nonzero(finite[ocp.u_index[k]])[0]) for k in range(ocp.N)]
    if len(set(xs)) != 1 or len(set(us)) != 1:
        return None
    return np.array(xs[0], dtype=np.int32), np.array(us[0], dtype=np.int32)


class HpipmBackend:
    """HPIPM's OCP QP through its C API (see the module docstring). One QP in memory: a solve uses
    the last linearization (the RTI always solves what it just prepared)."""

    name = "hpipm_direct"

    def __init__(self, ocp, prep: ca.Function, feedback: ca.Function, config,
                 cold_mode: str, warm_mode: str, iter_max: int = 100):
        stages, why = ocp.memo(("hpipm_stages", prep.name()), lambda: _stage_function(prep, ocp), persist=True)
        if stages is None:
            raise ValueError(why)
        self.ocp = ocp
        self.stages = compiled.DirectCall(stages, config)  # the linearization's stage blocks
        fb = ocp.memo(("hpipm_feedback", feedback.name()), lambda: _dense(feedback), persist=True)
        self._fb = compiled.DirectCall(fb, config)
        lin_out = dict(zip(stages.name_out(), self.stages.outputs, strict=True))
        # The feedback reads the linearization's own buffers: w, and g_own, lbx, ubx, cost_own.
        self._fb.share_input(0, self.stages.inputs[0])
        for i, name in ((2, "g_own"), (3, "lbx"), (4, "ubx"), (5, "cost_own")):
            self._fb.share_input(i, lin_out[name])
        self.stages.inputs[0][:] = 0.0
        self.stages()
        bounded = bounded_indices(lin_out["lbx"], lin_out["ubx"], ocp)
        if bounded is None:
            raise ValueError("the bounds differ between stages")
        self._idxbx, self._idxbu = bounded
        self._model = [lin_out[n] for n in ("A", "B", "b", "Q", "S", "R")]
        # The QP's gradient and bounds of the last linearization (read-only for callers).
        self.gradient, self.lbx, self.ubx, self._cost = self._fb.outputs
        self._dw = np.zeros(ocp.nw)
        self._lam_x = np.zeros(ocp.nw)
        self._lam_a = np.zeros(ocp.ng)
        self._out = np.zeros(2, dtype=np.int32)

        self._so = shim_library()
        handle = self._so.q2p_qp_new(
            ocp.N, ocp.nx, ocp.nu, len(self._idxbx), self._idxbx, len(self._idxbu), self._idxbu,
            HPIPM_MODES[cold_mode], HPIPM_MODES[warm_mode], int(iter_max), HPIPM_HSCALE,
            int(bool(getattr(config, "qp_unconstrained_first", True))),
        )
        if not handle:
            raise MemoryError("HPIPM workspace allocation failed")
        self._handle = handle
        self._free = self._so.q2p_qp_free
        self._model_args = (self._handle, *(native.pointer(m) for m in self._model))
        self._solve_args = (*(native.pointer(a) for a in (self.gradient, self.lbx, self.ubx, self._dw, self._lam_x,
                                                             self._lam_a)), native.pointer(self._out, _I32))
        self._linearized = 0  # a counter: which linearization the QP holds

    def __del__(self):
        handle = getattr(self, "_handle", None)
        if handle:  # a NULL pointer is false
            self._free(handle)
            self._handle = None

    def set_iter_max(self, iter_max: int, warm: bool = True) -> None:
        """The IPM's iteration cap of the warm (or cold) setting (tests provoke failures with it)."""
        self._so.q2p_qp_set_iter_max(self._handle, 1 if warm else 0, int(iter_max))

    def linearize(self, w: np.ndarray, d=None) -> int:
        self.stages.inputs[0][:] = w
        if d is not None and self.stages.inputs[1].size:
            self.stages.inputs[1][:] = d  # the disturbance block (offset-free tracking)
        self.stages()
        self._so.q2p_qp_set_model(*self._model_args)
        self._linearized += 1
        return self._linearized

    def solve(self, prepared, w, p, lam_x, lam_a, warm: bool) -> QpStep:
        if prepared != self._linearized:
            raise RuntimeError("the QP holds another linearization than the one to solve")
        self._fb.inputs[1][:] = p
        self._fb()
        self._so.q2p_qp_solve(self._handle, 1 if warm else 0, *self._solve_args)
        status, iterations = int(self._out[0]), int(self._out[1])
        return QpStep(
            dw=self._dw,
            lam_x=self._lam_x.copy(),
            lam_a=self._lam_a.copy(),
            cost=float(self._cost[0]),
            status=HPIPM_STATUS[status] if 0 <= status < len(HPIPM_STATUS) else str(status),
            iterations=iterations,
            success=status == 0,
        )


def make_backend(ocp, prep, feedback, h_sp, a_sp, cold_opts: dict, warm_opts: dict):
    """HpipmBackend where it applies (qp_solver hpipm, qp_direct, a stage-wise QP),
    else ConicBackend (logged when the direct one was asked for and could not be built)."""
    cfg = ocp.config
    if cfg.qp_solver == "hpipm" and getattr(cfg, "qp_direct", True):
        try:
            return HpipmBackend(ocp, prep, feedback, cfg,
                                cold_mode=cold_opts.get("hpipm", {}).get("mode", "robust"),
                                warm_mode=warm_opts.get("hpipm", {}).get("mode", "robust"),
                                iter_max=warm_opts.get("hpipm", {}).get("iter_max", 100))
        except ValueError as exc:
            LOG.warning("HPIPM direct interface not applicable (%s): CasADi's conic interface", exc)
    prep_c = compiled.maybe_compile(prep, cfg) if cfg.codegen else prep
    feedback_c = compiled.maybe_compile(feedback, cfg) if cfg.codegen else feedback
    return ConicBackend(prep_c, feedback_c, h_sp, a_sp, cfg.qp_solver, cold_opts, warm_opts)
